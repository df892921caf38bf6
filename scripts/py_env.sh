#!/usr/bin/env bash
# Creates (or reuses) the virtual environment the Python tests use, at ~/.cache/geloc/venv
# (or $GELOC_VENV), and builds + installs the `geloc` package into it.
# Env: GELOC_VENV (venv path), GELOC_PY_PROFILE (cargo profile, e.g. release), CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${GELOC_VENV:-$HOME/.cache/geloc/venv}"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
# Build the `geloc` package (crates/py, PyO3 abi3) into the venv; cargo keeps it incremental.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
VIRTUAL_ENV="$venv" "$venv/bin/maturin" develop --quiet -m crates/py/Cargo.toml ${GELOC_PY_PROFILE:+--profile "$GELOC_PY_PROFILE"}
