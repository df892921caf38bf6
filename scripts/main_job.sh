#!/usr/bin/env bash
# The main job on embedded synthetic data. Grows into `geloc demo` as stages land.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
out="${1:-out/main_job}"
cargo build --release --locked
"$CARGO_TARGET_DIR/release/geloc" --version
