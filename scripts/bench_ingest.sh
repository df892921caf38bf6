#!/usr/bin/env bash
# Benchmark `geloc ingest` per adapter (issues 5 and 6, "Performance"): for each of the ten
# datasets, synthesise a fixed layout (`geloc synth --layout <name> --scenes S --frames F`),
# ingest it on one core and on every core, and run the codec-only bound
# (crates/ingest/examples/codec_bound.rs: decode the same inputs, encode the same outputs with
# the same codecs, nothing else) the same two ways. Prints a markdown table of medians over R
# runs.
#
# "1 core" runs are pinned to CPU 0 (`taskset -c 0`, `--threads 1`) and measured in process
# CPU time (user + sys: ingest by `perf stat -e task-clock` over the whole process, or
# /usr/bin/time where perf cannot count, the bound by its own
# per-thread counters over its timed part), which other load on the machine barely changes;
# ingest/bound there is the CPU-time ratio (target <= 1.3x), given as the ratio of the two
# medians and as the median of the per-run ratios (ingest and bound runs alternate, so each
# per-run ratio compares runs made moments apart), with the smallest and largest per-run
# ratio beside it. "N cores" runs use every core
# (`--threads 0` / `--threads N`) and are wall time, as is the scaling (wall 1 core / wall N
# cores): those need an idle machine, so the load average is printed before and after.
#
# With --instructions, each ingest (1 thread) and each bound run once under callgrind instead
# (valgrind; the bound counted only inside its per-item work function; ingest on its AVX2
# path at most, as valgrind cannot run AVX-512) and the table gives instruction counts and
# their ratio: not the target metric (time), but deterministic, so that a change can be
# judged on a busy machine where CPU-time ratios drift by +-0.1.
#
# Usage: bash scripts/bench_ingest.sh [--scenes S] [--frames F] [--runs R] [--size SIZE]
#                                    [--driver bin|example] [--instructions] [DATASET ...]
#        (defaults: 8 scenes x 16 frames, 3 runs, all datasets; SIZE = `default` (each layout
#        writer's small default), `real` (each dataset's typical release size, see
#        real_size below, and for Waymo and ScanNet++ release-like scene lengths, see
#        shape_of) or WxH for
#        every dataset; --driver example runs the same library calls
#        through crates/ingest/examples/ingest_run.rs instead of the `geloc` binary, which
#        needs fewer crates built)
# Env:   CARGO_TARGET_DIR (default ~/.cache/geloc/target), GELOC_BENCH_PROFILE (default
#        release), BENCH_DIR (default a temporary directory, removed at the end),
#        GELOC_BENCH_NO_FSYNC=1 (example driver only: ingest without fsync, to measure its share),
#        GELOC_BENCH_NO_BUILD=1 (use the binaries already under CARGO_TARGET_DIR as they are),
#        GELOC_DIRECT_IO=off (ingest writes its durable shards through the page cache instead
#        of with direct I/O, to measure what direct I/O buys).
set -euo pipefail
ROOT="$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
PROFILE="${GELOC_BENCH_PROFILE:-release}"
SCENES=8 FRAMES=16 RUNS=3 DRIVER=bin SIZE=default INSTR=0
DATASETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --scenes) SCENES="$2"; shift 2 ;;
    --frames) FRAMES="$2"; shift 2 ;;
    --runs) RUNS="$2"; shift 2 ;;
    --size) SIZE="$2"; shift 2 ;;
    --driver) DRIVER="$2"; shift 2 ;;
    --instructions) INSTR=1; shift ;;
    -h|--help) sed -n '2,40p' "$0"; exit 0 ;;
    *) DATASETS+=("$1"); shift ;;
  esac
done
[ ${#DATASETS[@]} -gt 0 ] || DATASETS=(arkitscenes blendedmvs co3d habitat megadepth \
  realestate10k scannetpp staticthings3d waymo wildrgbd)

# Typical image size of each release (datasets.md): ARKitScenes lowres_wide 256x192,
# BlendedMVS low-res 768x576, Habitat renders 512x512, RealEstate10K frames 640x360,
# StaticThings3D 960x540; Waymo 1920x1280 (its front cameras; the writer gives all five that
# size, the release's side cameras are 1920x886), with the release's 64 x 2650 TOP lidar
# (the writer's rule beyond 512 px); CO3D (portrait), MegaDepth, ScanNet++ and WildRGB-D vary
# per sequence and get a VGA-class size.
real_size() {
  case "$1" in
    arkitscenes) echo 256x192 ;; blendedmvs) echo 768x576 ;; co3d) echo 480x640 ;;
    habitat) echo 512x512 ;; megadepth) echo 1024x768 ;; realestate10k) echo 640x360 ;;
    scannetpp) echo 640x480 ;; staticthings3d) echo 960x540 ;; waymo) echo 1920x1280 ;;
    wildrgbd) echo 640x480 ;; *) echo "" ;;
  esac
}
# Scenes and frames per scene of a dataset's run ("S F"). With --size real, Waymo gets
# segments of F time steps (5 F views: a release segment has about 199 steps of five
# cameras) and S / 4 of them (at least 2): the same number of views as S scenes of F frames
# would give, but each segment's set-up (five undistortion maps, built once per segment) is
# shared by 4x more views, closer to a release segment, which shares it by 50x more.
# ScanNet++ likewise gets S / 4 scenes (at least 2) of 4 F frames (4 F DSLR and 4 F iPhone
# views each): its per-scene set-up (the fisheye and radial-tangential undistortion maps,
# the mesh) is shared by 4x more views; a release scene has hundreds of DSLR images and
# thousands of iPhone frames.
shape_of() { # dataset -> "scenes frames"
  if [ "$SIZE" = real ] && [ "$1" = waymo ]; then
    echo "$(( SCENES / 4 > 2 ? SCENES / 4 : 2 )) $(( FRAMES * 5 ))"
  elif [ "$SIZE" = real ] && [ "$1" = scannetpp ]; then
    echo "$(( SCENES / 4 > 2 ? SCENES / 4 : 2 )) $(( FRAMES * 4 ))"
  else
    echo "$SCENES $FRAMES"
  fi
}
size_of() { # dataset -> "" (layout default) or WxH
  case "$SIZE" in
    default) echo "" ;;
    real) real_size "$1" ;;
    *) echo "$SIZE" ;;
  esac
}

WAYMO_SHAPE=""
[ "$SIZE" != real ] || WAYMO_SHAPE=" (waymo: $(shape_of waymo | sed 's/ / segments x /') views;\
 scannetpp: $(shape_of scannetpp | sed 's/ / scenes x /') frames)"

dir="$PROFILE"; [ "$PROFILE" = dev ] && dir=debug
BOUND="$CARGO_TARGET_DIR/$dir/examples/codec_bound"
build() { [ -n "${GELOC_BENCH_NO_BUILD:-}" ] || (cd "$ROOT" && cargo build --quiet --profile "$PROFILE" "$@"); }
if [ "$DRIVER" = bin ]; then
  build --bin geloc
  GELOC="$CARGO_TARGET_DIR/$dir/geloc"
  synth() { # dataset out [WxH]
    local sz=() sf
    [ -z "${3:-}" ] || sz=(--width "${3%x*}" --height "${3#*x}")
    read -r -a sf < <(shape_of "$1")
    "$GELOC" synth --layout "$1" --scenes "${sf[0]}" --frames "${sf[1]}" --seed 1 "${sz[@]}" \
      --out "$2"
  }
  ingest_argv() { ARGV=("$GELOC" ingest --dataset "$1" --root "$2" --out "$3" --threads "$4" --quiet); }
else
  build -p geloc-ingest --example ingest_run
  RUN="$CARGO_TARGET_DIR/$dir/examples/ingest_run"
  synth() { local sf; read -r -a sf < <(shape_of "$1"); "$RUN" synth "$1" "${sf[@]}" "$2" ${3:+"$3"}; }
  ingest_argv() { ARGV=("$RUN" ingest "$1" "$2" "$3" "$4"); }
fi
build -p geloc-ingest --example codec_bound
WORK="${BENCH_DIR:-$(mktemp -d)}"
[ -n "${BENCH_DIR:-}" ] || trap 'rm -rf "$WORK"' EXIT
mkdir -p "$WORK"

median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
CORES=$(nproc)
PIN=(taskset -c 0)
# One ingest into a fresh store; prints "wall cpu user sys" (s).
ingest_once() { # dataset root threads pinned(0/1)
  local pin=()
  [ "$4" = 1 ] && pin=("${PIN[@]}")
  rm -rf "$WORK/store"
  ingest_argv "$1" "$2" "$WORK/store" "$3"
  if [ "$PERF" = 1 ]; then
    # perf's task-clock: the CPU time of every thread of the process, to the microsecond
    # (GNU time's %U/%S print 10 ms steps, too coarse for sub-second runs).
    local t0 t1
    t0=$(date +%s.%N)
    "${pin[@]}" perf stat -x, -e task-clock,user_time,system_time -o "$WORK/time" "${ARGV[@]}" \
      > /dev/null 2>&1
    t1=$(date +%s.%N)
    awk -F, -v w="$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')" \
      '$3 == "task-clock" { c = $1 / 1000 } $3 == "user_time" { u = $1 / 1e9 }
       $3 == "system_time" { s = $1 / 1e9 }
       END { printf "%.4f %.4f %.4f %.4f\n", w, c, u, s }' "$WORK/time"
  else
    "${pin[@]}" /usr/bin/time -f "%e %U %S" -o "$WORK/time" "${ARGV[@]}" > /dev/null 2>&1
    awk '{ printf "%s %.3f %s %s\n", $1, $2 + $3, $2, $3 }' "$WORK/time"
  fi
}
# CPU time source for ingest runs: perf stat when it can count task-clock here.
PERF=0
if command -v perf > /dev/null && perf stat -x, -e task-clock -o /dev/null true > /dev/null 2>&1; then
  PERF=1
fi
# The files one (untimed) ingest run opens, for the bound's --inputs (strace; without it the
# bound decodes every depth-like file of the layout, also those ingest never reads).
INPUTS=()
trace_inputs() { # dataset root
  INPUTS=()
  command -v strace > /dev/null || return 0
  rm -rf "$WORK/store_trace"
  ingest_argv "$1" "$2" "$WORK/store_trace" 1
  strace -f -qq -e trace=open,openat -o "$WORK/strace" "${ARGV[@]}" > /dev/null 2>&1 || return 0
  sed -n 's/.*open[a-z]*([^"]*"\([^"]*\)".*= [0-9][0-9]*.*/\1/p' "$WORK/strace" \
    | sort -u > "$WORK/inputs"
  rm -rf "$WORK/store_trace" "$WORK/strace"
  INPUTS=(--inputs "$WORK/inputs")
}
# One timed run of the bound (its work list is built first, untimed); prints
# "wall cpu user sys" (s).
bound_once() { # root store threads pinned(0/1)
  local pin=()
  [ "$4" = 1 ] && pin=("${PIN[@]}")
  "${pin[@]}" "$BOUND" --root "$1" --store "$2" --threads "$3" --runs 1 "${INPUTS[@]}" \
    | sed -n 's/.*median_s=\([0-9.]*\) cpu_s=\([0-9.]*\).*user_s=\([0-9.]*\) sys_s=\([0-9.]*\).*/\1 \2 \3 \4/p'
}
col() { cut -d' ' -f"$2" "$WORK/$1" | median; }
# Median over the runs of (column 2 of file a, run k) / (column 2 of file b, run k): the runs
# alternate, so each ratio compares an ingest run and a bound run made moments apart, which
# cancels slow drifts in the machine's speed that the ratio of the two medians keeps.
pair_ratios() { paste -d' ' "$WORK/$1" "$WORK/$2" | awk '{ if ($6 > 0) printf "%.4f\n", $2 / $6 }'; }
pair_ratio() { pair_ratios "$1" "$2" | median; }
# The smallest and the largest per-run ratio, "a-b": the spread that the median hides (on a
# noisy host the same binary against itself spreads by +-0.3).
pair_range() { pair_ratios "$1" "$2" | sort -g | awk 'NR == 1 { a = $1 } { b = $1 } END { printf "%.2f-%.2f", a, b }'; }
rate() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", a / b }'; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; }
# "a/b" as "N.NNx", or "n/a" when b is 0 (the kernel's CPU-time split is tick-sampled: a
# bound of a few ms can show no user time at all).
ratio_x() { awk -v a="$1" -v b="$2" 'BEGIN { if (b > 0) printf "%.2fx", a / b; else printf "n/a" }'; }

# Synthesises dataset $1's layout into $raw (size $sz) and traces its inputs; on failure prints
# a skip row padded with the empty cells $2 and returns 1.
prepare() { # dataset empty-cells
  raw="$WORK/$1"
  rm -rf "$raw"
  sz=$(size_of "$1")
  if ! synth "$1" "$raw" "$sz" > /dev/null 2>&1; then
    echo "| $1 | ${sz:-default} | (skipped: \`geloc synth --layout $1\` failed) $2"
    return 1
  fi
  trace_inputs "$1" "$raw"
  # The layout writer leaves up to ~1.5 GB of dirty pages: flush them now, so that their
  # writeback does not overlap the timed runs.
  sync
}
# Instruction counts (--instructions): prints "ingest_ir bound_ir".
instructions() { # dataset root
  rm -rf "$WORK/store"
  ingest_argv "$1" "$2" "$WORK/store" 1
  # (valgrind cannot run AVX-512: ingest's widest path under it is AVX2.)
  GELOC_SIMD="${GELOC_SIMD:-avx2}" valgrind --tool=callgrind \
    --callgrind-out-file="$WORK/cg.ingest" "${ARGV[@]}" > /dev/null 2>&1
  valgrind --tool=callgrind --callgrind-out-file="$WORK/cg.bound" \
    --toggle-collect='codec_bound::do_work' "$BOUND" --root "$2" --store "$WORK/store" \
    --threads 1 --runs 1 "${INPUTS[@]}" > /dev/null 2>&1
  local a b
  a=$(sed -n 's/^summary: *//p' "$WORK/cg.ingest")
  b=$(sed -n 's/^summary: *//p' "$WORK/cg.bound")
  echo "${a:-0} ${b:-0}"
}
if [ "$INSTR" = 1 ]; then
  command -v valgrind > /dev/null || { echo "--instructions needs valgrind" >&2; exit 2; }
  echo "instructions (callgrind, 1 thread); $SCENES scenes x $FRAMES frames$WAYMO_SHAPE; size: $SIZE;" \
    "driver: $DRIVER"
  echo
  echo "| dataset | size | views | ingest (Ir) | bound (Ir) | ingest/bound (Ir) |"
  echo "|---|---|---|---|---|---|"
  for ds in "${DATASETS[@]}"; do
    prepare "$ds" "||||" || continue
    read -r ir_i ir_b < <(instructions "$ds" "$raw")
    views=$("$BOUND" --root "$raw" --store "$WORK/store" --threads 1 --runs 1 \
      | sed -n 's/views=\([0-9]*\).*/\1/p')
    echo "| $ds | ${sz:-default} | $views | $ir_i | $ir_b | $(ratio "$ir_i" "$ir_b")x |"
    rm -rf "$raw" "$WORK/store"
  done
  exit 0
fi

echo "cpu: $CORES cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs);" \
  "uptime at start: $(uptime); $SCENES scenes x $FRAMES frames$WAYMO_SHAPE; size: $SIZE;" \
  "medians of $RUNS runs; driver: $DRIVER"
echo
echo "| dataset | size | views | ingest 1 core (views/CPU-s) | bound 1 core (views/CPU-s) |" \
  "ingest/bound 1 core (CPU) | median of per-run CPU ratios | per-run CPU ratios (min-max) |" \
  "user ingest/bound 1 core |" \
  "sys ms/view ingest (bound) |" \
  "ingest/bound 1 core (wall) | ingest $CORES cores (views/s) |" \
  "bound $CORES cores (views/s) | ingest/bound $CORES cores (wall) |" \
  "scaling ingest ($CORES/1, wall) | scaling bound ($CORES/1, wall) | ingest CPU $CORES/1 |" \
  "bound CPU $CORES/1 |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
for ds in "${DATASETS[@]}"; do
  prepare "$ds" "||||||||||||||||" || continue
  # Ingest and bound alternate, so that both see the same load on the machine.
  : > "$WORK/i1"; : > "$WORK/in"; : > "$WORK/b1"; : > "$WORK/bn"
  for _ in $(seq "$RUNS"); do
    ingest_once "$ds" "$raw" 1 1 >> "$WORK/i1"
    bound_once "$raw" "$WORK/store" 1 1 >> "$WORK/b1"
    ingest_once "$ds" "$raw" 0 0 >> "$WORK/in"
    bound_once "$raw" "$WORK/store" "$CORES" 0 >> "$WORK/bn"
  done
  views=$("$BOUND" --root "$raw" --store "$WORK/store" --threads 1 --runs 1 \
    | sed -n 's/views=\([0-9]*\).*/\1/p')
  w_i1=$(col i1 1) c_i1=$(col i1 2) w_in=$(col in 1) c_in=$(col in 2)
  w_b1=$(col b1 1) c_b1=$(col b1 2) w_bn=$(col bn 1) c_bn=$(col bn 2)
  u_i1=$(col i1 3) s_i1=$(col i1 4) u_b1=$(col b1 3) s_b1=$(col b1 4)
  ms() { awk -v a="$1" -v n="$views" 'BEGIN { printf "%.3f", 1000 * a / n }'; }
  echo "| $ds | ${sz:-default} | $views | $(rate "$views" "$c_i1") | $(rate "$views" "$c_b1") |" \
    "$(ratio "$c_i1" "$c_b1")x | $(awk -v r="$(pair_ratio i1 b1)" 'BEGIN { printf "%.2fx", r }') |" \
    "$(pair_range i1 b1) |" \
    "$(ratio_x "$u_i1" "$u_b1") | $(ms "$s_i1") ($(ms "$s_b1")) |" \
    "$(ratio "$w_i1" "$w_b1")x | $(rate "$views" "$w_in") |" \
    "$(rate "$views" "$w_bn") | $(ratio "$w_in" "$w_bn")x | $(ratio "$w_i1" "$w_in") |" \
    "$(ratio "$w_b1" "$w_bn") | $(ratio "$c_in" "$c_i1") | $(ratio "$c_bn" "$c_b1") |"
  rm -rf "$raw" "$WORK/store"
done
echo
echo "uptime at end: $(uptime)"
echo "ingest times are the whole ingest process (start-up, listing, journal, shard files, fsync,"
traced=$(command -v strace > /dev/null && echo yes || echo "no: every depth-like file")
echo "manifest); the bound times only its codec work, on the files ingest opened (strace: $traced)."
echo "'ingest CPU $CORES/1' and 'bound CPU $CORES/1' are the CPU time of the $CORES-core run over"
echo "the 1-core run (1.00 = no parallel overhead; the same figure for both means the extra CPU"
echo "comes from the cores slowing each other down, not from ingest's own parallel structure)."
echo "'user' and 'sys' split the 1-core CPU time (perf / getrusage): kernel time is mostly reading"
echo "the inputs (both) and, for ingest, writing the store and faulting in fresh buffers."
