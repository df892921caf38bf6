#!/usr/bin/env bash
# Reader benchmark (issue 8): pairs per second per core of the Rust batch reader (two decoded
# 512x384 images + both stride-8 point grids + poses + correspondences) against
#   (a) the JPEG-decode-only bound on the same bytes (target >= 0.8x), and
#   (b) a DUSt3R-style per-pair Python loader (OpenCV/PIL + numpy: JPEG, 16-bit depth PNG, npz,
#       crop/resize, unprojection, correspondences) on the same views (target >= 10x).
# Usage: scripts/bench_reader.sh [scenes] [frames] [batch] [rounds]
# Env: BENCH_DIR (default: a temp dir), BENCH_VENV (default ~/.cache/geloc/venv-bench-reader),
#      BENCH_SRC_W / BENCH_SRC_H: size of the synthetic source images (default 512x384, the
#      DUSt3R loader's best case: nothing to resize; the shards always hold 512x384),
#      BENCH_JPEG_QUALITY / BENCH_JPEG_SUBSAMPLING (4:2:0 or 4:4:4): JPEG settings of the
#      shards and of the loader's files (default: geloc build's defaults),
#      CARGO_TARGET_DIR as usual.
# ROUNDS paired rounds (Rust, then the Python loader with OpenCV I/O as DUSt3R, then with PIL
# only; BENCH_PY_IO=cv2 for one): medians of the rates per process CPU second (the per-core
# rate on a loaded machine) and per wall second, ratios per round then their median; the load
# average is printed.
set -euo pipefail
cd "$(dirname "$0")/.."
SCENES=${1:-4}
FRAMES=${2:-16}
BATCH=${3:-32}
ROUNDS=${4:-3}
DIR=${BENCH_DIR:-$(mktemp -d)}
VENV=${BENCH_VENV:-$HOME/.cache/geloc/venv-bench-reader}

if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import numpy, PIL, cv2" 2>/dev/null; then
    [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet numpy pillow opencv-python-headless
fi

echo "uptime before: $(uptime)" >&2
cargo build --release -p geloc-train --example bench_reader
BIN=${CARGO_TARGET_DIR:-target}/release/examples/bench_reader
# Paired rounds: Rust (1 round of each phase) then Python (1 round), ROUNDS times, so load
# drift hits both alike; the first Rust run builds the shards and the loader's files.
RUST=() PY=()
for i in $(seq 1 "$ROUNDS"); do
    REUSE=$([ "$i" -gt 1 ] && echo 1 || echo 0)
    RUST+=("$(BENCH_REUSE=$REUSE "$BIN" "$DIR" "$SCENES" "$FRAMES" "$BATCH" 1 "${BENCH_SRC_W:-512}" \
        "${BENCH_SRC_H:-384}" ${BENCH_JPEG_QUALITY:+"$BENCH_JPEG_QUALITY"} \
        ${BENCH_JPEG_SUBSAMPLING:+"$BENCH_JPEG_SUBSAMPLING"})")
    for io in ${BENCH_PY_IO:-cv2 pil}; do
        PY+=("$(OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
            "$VENV/bin/python" scripts/bench_reader/dust3r_loader.py "$DIR/dust3r" 1000000 1 "$io")")
    done
done
echo "uptime after: $(uptime)" >&2
"$VENV/bin/python" - "${#RUST[@]}" "${RUST[@]}" "${PY[@]}" <<'PY'
import json, statistics as st, sys
n = int(sys.argv[1])
rust = [json.loads(x) for x in sys.argv[2:2 + n]]
py = [json.loads(x) for x in sys.argv[2 + n:]]
med = lambda xs: round(st.median(xs), 3)
num = lambda k: all(isinstance(r[k], (int, float)) and not isinstance(r[k], bool) for r in rust)
out = {k: (med([r[k] for r in rust]) if isinstance(v, float) and num(k) else v)
       for k, v in rust[0].items()}
out["rounds"] = n
out["loadavg_per_round"] = [r["loadavg_start"] for r in rust]
ios = sorted({p["python_io"] for p in py}, key=lambda s: s != "cv2")
for io in ios:
    ps = [p for p in py if p["python_io"] == io]
    for k in ("python_pairs_per_s_1core", "python_pairs_per_cpu_s_1core",
              "pil_jpeg_decode_only_pairs_per_cpu_s_1core"):
        out[f"{io}_{k}"] = med([p[k] for p in ps])
    # Per-round ratio (Rust round i against the Python run right after it), then the median.
    out[f"rust_over_python_{io}_per_core"] = med(
        [r["reader_pairs_per_cpu_s_1thread"] / p["python_pairs_per_cpu_s_1core"] for r, p in zip(rust, ps)])
    out[f"rust_over_python_{io}_wall"] = med(
        [r["reader_pairs_per_s_1thread"] / p["python_pairs_per_s_1core"] for r, p in zip(rust, ps)])
print(json.dumps(out, indent=2))
print(f"JPEG q{out['jpeg_quality']} {out['jpeg_subsampling']} (shards and the loader's files); "
      f"medians of {n} paired rounds; load average per round {out['loadavg_per_round']}")
print(f"reader / JPEG-decode bound: {out['reader_over_decode_bound_cpu']:.3f} per CPU second, "
      f"{out['reader_over_decode_bound']:.3f} wall (target >= 0.8)")
for io in ios:
    print(f"reader / Python DUSt3R-style loader ({io} I/O), per core (CPU time): "
          f"{out[f'rust_over_python_{io}_per_core']:.1f}x (target >= 10); wall: {out[f'rust_over_python_{io}_wall']:.1f}x")
print(f"pairs per CPU second: reader {out['reader_pairs_per_cpu_s_1thread']:.1f}, decode bound "
      f"{out['jpeg_decode_only_pairs_per_cpu_s_1thread']:.1f}, "
      + ", ".join(f"Python ({io}) {out[f'{io}_python_pairs_per_cpu_s_1core']:.1f}" for io in ios)
      + f"; all {out['threads_all']} threads: {out['reader_pairs_per_s_all_threads']:.1f} pairs/s wall")
print(f"decoded views per pair: {out['decoded_views_per_pair']:.2f} (batches of distinct views); "
      f"chain order ({out['chain_order_decoded_views_per_pair']:.2f} decodes per pair): "
      f"{out['reader_pairs_per_cpu_s_1thread_chain_order']:.1f} pairs/CPU-s")
print(f"diagnostic decode-only, pairs/CPU-s: PIL (libjpeg-turbo) on the loader's "
      f"{out['source_size'][0]}x{out['source_size'][1]} files {out[f'{ios[-1]}_pil_jpeg_decode_only_pairs_per_cpu_s_1core']:.1f}; "
      f"zune-jpeg on the 512x384 shard JPEGs {out['jpeg_decode_only_pairs_per_cpu_s_1thread']:.1f} direct, "
      f"{out['image_crate_decode_pairs_per_cpu_s_1thread']:.1f} through the image crate")
PY
