#!/usr/bin/env bash
# Benchmark `geloc ingest` per adapter (issues 5 and 6, "Performance"): for each of the ten
# datasets, synthesise a fixed layout (`geloc synth --layout <name> --scenes S --frames F`),
# ingest it with 1 thread and with every core (--threads 0), and run the codec-only bound
# (crates/ingest/examples/codec_bound.rs: decode the same inputs, encode the same outputs with
# the same codecs, nothing else) with the same thread counts. Prints a markdown table of
# medians over R runs: views/s of ingest and of the bound, their ratio (target <= 1.3x) and the
# core-scaling ratio (views/s on all cores / on 1 core).
#
# Usage: bash scripts/bench_ingest.sh [--scenes S] [--frames F] [--runs R] [--driver bin|example]
#                                    [DATASET ...]
#        (defaults: 4 scenes x 8 frames at each layout's default size, 3 runs, all datasets;
#        --driver example runs the same library calls through crates/ingest/examples/ingest_run.rs
#        instead of the `geloc` binary, which needs fewer crates built)
# Env:   CARGO_TARGET_DIR (default ~/.cache/geloc/target), GELOC_BENCH_PROFILE (default
#        release), BENCH_DIR (default a temporary directory, removed at the end).
set -euo pipefail
ROOT="$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
PROFILE="${GELOC_BENCH_PROFILE:-release}"
SCENES=4 FRAMES=8 RUNS=3 DRIVER=bin
DATASETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --scenes) SCENES="$2"; shift 2 ;;
    --frames) FRAMES="$2"; shift 2 ;;
    --runs) RUNS="$2"; shift 2 ;;
    --driver) DRIVER="$2"; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) DATASETS+=("$1"); shift ;;
  esac
done
[ ${#DATASETS[@]} -gt 0 ] || DATASETS=(arkitscenes blendedmvs co3d habitat megadepth \
  realestate10k scannetpp staticthings3d waymo wildrgbd)

dir="$PROFILE"; [ "$PROFILE" = dev ] && dir=debug
BOUND="$CARGO_TARGET_DIR/$dir/examples/codec_bound"
if [ "$DRIVER" = bin ]; then
  (cd "$ROOT" && cargo build --quiet --profile "$PROFILE" --bin geloc)
  GELOC="$CARGO_TARGET_DIR/$dir/geloc"
  synth() { "$GELOC" synth --layout "$1" --scenes "$SCENES" --frames "$FRAMES" --seed 1 --out "$2"; }
  run_ingest() { "$GELOC" ingest --dataset "$1" --root "$2" --out "$3" --threads "$4" --quiet; }
else
  (cd "$ROOT" && cargo build --quiet --profile "$PROFILE" -p geloc-ingest --example ingest_run)
  RUN="$CARGO_TARGET_DIR/$dir/examples/ingest_run"
  synth() { "$RUN" synth "$1" "$SCENES" "$FRAMES" "$2"; }
  run_ingest() { "$RUN" ingest "$1" "$2" "$3" "$4"; }
fi
(cd "$ROOT" && cargo build --quiet --profile "$PROFILE" -p geloc-ingest --example codec_bound)
WORK="${BENCH_DIR:-$(mktemp -d)}"
[ -n "${BENCH_DIR:-}" ] || trap 'rm -rf "$WORK"' EXIT
mkdir -p "$WORK"

median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
# Median wall time (s) of `geloc ingest` over RUNS fresh stores.
ingest_time() { # dataset root threads
  for _ in $(seq "$RUNS"); do
    rm -rf "$WORK/store"
    local t0 t1
    t0=$(date +%s.%N)
    run_ingest "$1" "$2" "$WORK/store" "$3" > /dev/null 2>&1
    t1=$(date +%s.%N)
    awk -v a="$t1" -v b="$t0" 'BEGIN { printf "%.6f\n", a - b }'
  done | median
}
bound_time() { # root store threads
  "$BOUND" --root "$1" --store "$2" --threads "$3" --runs "$RUNS" \
    | sed -n 's/.*median_s=\([0-9.]*\).*/\1/p'
}
rate() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", a / b }'; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; }

CORES=$(nproc)
echo "cpu: $CORES cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs);" \
  "load: $(cut -d' ' -f1-3 /proc/loadavg); $SCENES scenes x $FRAMES frames; medians of $RUNS runs"
echo
echo "| dataset | views | ingest 1 thr (views/s) | bound 1 thr (views/s) | ingest/bound 1 thr |" \
  "ingest $CORES thr (views/s) | bound $CORES thr (views/s) | ingest/bound $CORES thr |" \
  "scaling ingest ($CORES/1) | scaling bound ($CORES/1) |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for ds in "${DATASETS[@]}"; do
  raw="$WORK/$ds"
  rm -rf "$raw"
  if ! synth "$ds" "$raw" > /dev/null 2>&1; then
    echo "| $ds | (skipped: \`geloc synth --layout $ds\` is not registered) | | | | | | | | |"
    continue
  fi
  t_i1=$(ingest_time "$ds" "$raw" 1)
  t_in=$(ingest_time "$ds" "$raw" 0)
  views=$("$BOUND" --root "$raw" --store "$WORK/store" --threads 1 --runs 1 \
    | sed -n 's/views=\([0-9]*\).*/\1/p')
  t_b1=$(bound_time "$raw" "$WORK/store" 1)
  t_bn=$(bound_time "$raw" "$WORK/store" "$CORES")
  echo "| $ds | $views | $(rate "$views" "$t_i1") | $(rate "$views" "$t_b1") |" \
    "$(ratio "$t_i1" "$t_b1")x | $(rate "$views" "$t_in") | $(rate "$views" "$t_bn") |" \
    "$(ratio "$t_in" "$t_bn")x | $(ratio "$t_i1" "$t_in") | $(ratio "$t_b1" "$t_bn") |"
  rm -rf "$raw" "$WORK/store"
done
echo
echo "driver: $DRIVER. ingest time is the wall time of the whole ingest process (start-up, listing,"
echo "journal, shard files, fsync, manifest); the bound times only its codec work."
