#!/usr/bin/env bash
# Benchmark geloc's weighted RANSAC PnP (robust and paper modes) against OpenCV, PoseLib and
# the NumPy reference of the paper on the shared PNPB problems, one thread, in one run.
#
# Usage: bash scripts/bench_pnp.sh [--n 200] [--outliers 0,0.3,0.6,0.8] [...bench.py flags]
# Env:   GELOC_BENCH_VENV (default ~/.cache/geloc/venv-bench), GELOC_BENCH_DIR (default
#        ~/.cache/geloc/bench-pnp: data/ and results/), CARGO_TARGET_DIR.
# Needs the shared directory next to the repository checkout (../shared).
set -euo pipefail
ROOT="$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
SHARED="$ROOT/../shared"
[ -f "$SHARED/bench/pnp/gen.py" ] || { echo "missing $SHARED/bench/pnp/gen.py" >&2; exit 2; }
VENV="${GELOC_BENCH_VENV:-$HOME/.cache/geloc/venv-bench}"
WORK="${GELOC_BENCH_DIR:-$HOME/.cache/geloc/bench-pnp}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"

if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/python" -c "import numpy, cv2, poselib, pycolmap" 2>/dev/null ||
  "$VENV/bin/pip" install --quiet numpy opencv-python-headless poselib pycolmap

(cd "$ROOT" && cargo build --release --bin geloc)
mkdir -p "$WORK"
"$VENV/bin/python" "$ROOT/scripts/bench_pnp/bench.py" --shared "$SHARED" \
  --geloc "$CARGO_TARGET_DIR/release/geloc" --data "$WORK/data" --out "$WORK/results" "$@"
