#!/usr/bin/env bash
# Reader benchmark (issue 8): pairs per second per core of the Rust batch reader (two decoded
# 512x384 images + both stride-8 point grids + poses + correspondences) against
#   (a) the JPEG-decode-only bound on the same bytes (target >= 0.8x), and
#   (b) a DUSt3R-style per-pair Python loader (PIL + numpy: JPEG, 16-bit depth PNG, npz,
#       crop/resize, unprojection, correspondences) on the same views (target >= 10x).
# Usage: scripts/bench_reader.sh [scenes] [frames] [batch] [rounds]
# Env: BENCH_DIR (default: a temp dir), BENCH_VENV (default ~/.cache/geloc/venv-bench-reader),
#      BENCH_SRC_W / BENCH_SRC_H: size of the synthetic source images (default 512x384, the
#      DUSt3R loader's best case: nothing to resize; the shards always hold 512x384),
#      CARGO_TARGET_DIR as usual.
set -euo pipefail
cd "$(dirname "$0")/.."
SCENES=${1:-4}
FRAMES=${2:-16}
BATCH=${3:-32}
ROUNDS=${4:-3}
DIR=${BENCH_DIR:-$(mktemp -d)}
VENV=${BENCH_VENV:-$HOME/.cache/geloc/venv-bench-reader}

if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import numpy, PIL" 2>/dev/null; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet numpy pillow
fi

cargo build --release -p geloc-train --example bench_reader
BIN=${CARGO_TARGET_DIR:-target}/release/examples/bench_reader
RUST_JSON=$("$BIN" "$DIR" "$SCENES" "$FRAMES" "$BATCH" "$ROUNDS" "${BENCH_SRC_W:-512}" "${BENCH_SRC_H:-384}")
PY_JSON=$(OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
    "$VENV/bin/python" scripts/bench_reader/dust3r_loader.py "$DIR/dust3r" 1000000 1)
"$VENV/bin/python" - "$RUST_JSON" "$PY_JSON" <<'PY'
import json, sys
r, p = json.loads(sys.argv[1]), json.loads(sys.argv[2])
out = dict(r, **p)
out["rust_over_python_per_core"] = round(r["reader_pairs_per_s_1thread"] / p["python_pairs_per_s_1core"], 2)
print(json.dumps(out, indent=2))
print(f"reader / JPEG-decode bound: {r['reader_over_decode_bound']:.3f} (target >= 0.8)")
print(f"reader / Python DUSt3R-style loader, per core: {out['rust_over_python_per_core']:.1f}x (target >= 10)")
print(f"decoded views per pair: {r['decoded_views_per_pair']:.2f} (batches of distinct views); "
      f"chain order ({r['chain_order_decoded_views_per_pair']:.2f} decodes per pair): "
      f"{r['reader_pairs_per_s_1thread_chain_order']:.1f} pairs/s")
print(f"diagnostic: PIL (libjpeg-turbo) decode-only of the loader's {r['source_size'][0]}x{r['source_size'][1]} JPEG files "
      f"{p['pil_jpeg_decode_only_pairs_per_s_1core']:.1f} pairs/s; Rust (zune-jpeg) decode-only bound on the "
      f"512x384 shard JPEGs {r['jpeg_decode_only_pairs_per_s_1thread']:.1f} pairs/s")
PY
