#!/usr/bin/env bash
# Runs every test of the workspace: formatting, lints, Rust tests, Python tests.
# Usage: bash scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

# The Rust integration tests write their fixtures with the dataset's own kind of writer
# (numpy, h5py, gzip+json from Python), so the venv comes first.
echo "== python venv (numpy, h5py, maturin; the geloc package)"
bash scripts/py_env.sh
echo "== cargo fmt"
cargo fmt --all --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== cargo test"
cargo test --workspace --locked --no-fail-fast
echo "== fuzz target compiles"
bash scripts/fuzz.sh --check

if [ -d tests/python ]; then
  echo "== python tests"
  # The CLI binary `cargo test` just built (tests/python/test_py_cli.py runs it).
  export GELOC_BIN="$CARGO_TARGET_DIR/debug/geloc"
  "${GELOC_VENV:-$HOME/.cache/geloc/venv}/bin/python" -m pytest -q tests/python
fi
