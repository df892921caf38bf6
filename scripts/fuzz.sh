#!/usr/bin/env bash
# Coverage-guided fuzzing of every geloc parser (fuzz/fuzz_targets/*.rs: the shard reader and
# one target per ingest format) with cargo-fuzz + libFuzzer, each for a bounded time. Works on
# the stable toolchain: cargo fuzz needs nightly-only rustc flags (-Zsanitizer=address ...),
# which RUSTC_BOOTSTRAP=1 unlocks.
#
# Usage: bash scripts/fuzz.sh [SECONDS] [TARGET...]  build, then fuzz each TARGET (default:
#                                                    all) for SECONDS (default 60) each
#        bash scripts/fuzz.sh --build                build the instrumented targets only
#        bash scripts/fuzz.sh --check                type-check the fuzz crate (fast; CI)
#        bash scripts/fuzz.sh --list                 list the targets
# Each target starts from a seed corpus of valid files (fixtures, real samples, generated
# ones) in fuzz/corpus/<target>/; crashes are saved under fuzz/artifacts/<target>/ (both
# ignored by git). A summary line per target (executions, exec/s, corpus size, crash or ok)
# is printed at the end and written to fuzz/artifacts/summary.txt. Exit status 1 if any
# target crashed.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
base="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
export CARGO_TARGET_DIR="$base-fuzz"

all_targets() {
  sed -n 's/^name = "\(.*\)"$/\1/p' fuzz/Cargo.toml | tail -n +2
}

case "${1:-}" in
  --check) exec cargo check --locked --manifest-path fuzz/Cargo.toml --bins ;;
  --list) all_targets; exit 0 ;;
esac
if ! command -v cargo-fuzz >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked
fi
export RUSTC_BOOTSTRAP=1

seconds=60
if [ "${1:-}" != "--build" ] && [ $# -gt 0 ]; then
  seconds="$1"
  shift
fi
build_only=0
if [ "${1:-}" = "--build" ]; then
  build_only=1
  shift
fi
if [ $# -gt 0 ]; then targets=("$@"); else mapfile -t targets < <(all_targets); fi

# GELOC_FUZZ_NO_BUILD=1 fuzzes the binaries built last (e.g. while the tree is being edited).
if [ "${GELOC_FUZZ_NO_BUILD:-0}" != 1 ]; then
  (cd fuzz && cargo fuzz build -O)
fi
[ "$build_only" = 1 ] && exit 0
bindir="$CARGO_TARGET_DIR/$(rustc -vV | sed -n 's/^host: //p')/release"

real=/work/shared/data/real
fx=crates/ingest/tests/fixtures
# seed TARGET FILE...: copy existing files into the target's corpus.
seed() {
  local t="$1"
  shift
  mkdir -p "fuzz/corpus/$t"
  for f in "$@"; do
    [ -f "$f" ] && cp "$f" "fuzz/corpus/$t/seed-$(basename "$f")"
  done
  return 0
}
# seed_text TARGET NAME TEXT: a small hand-written valid input.
seed_text() {
  mkdir -p "fuzz/corpus/$1"
  printf '%b' "$3" >"fuzz/corpus/$1/seed-$2"
}

seed shard_reader crates/shard/tests/golden/v1.gshd
seed pfm "$fx/grey_le.pfm" "$fx/colour_be.pfm"
seed float3 "$fx/flow_3d.float3" "$fx/depth_2d.float3"
seed hdf5 "$fx/depth_chunked_gzip.h5" "$fx/depth_contiguous.h5"
seed npy "$fx"/*.npy
seed npz "$fx"/*.npz
seed jgz "$fx/frame_annotations.jgz" "$fx/sequence_annotations.jgz"
c="$real/colmap/maupertuis/reconstruction"
seed colmap_text "$c/cameras.txt"
for f in images points3D; do
  [ -f "$c/$f.txt" ] && head -c 6000 "$c/$f.txt" >"fuzz/corpus/colmap_text/seed-$f.txt"
done
b="$real/colmap/test_colmap_bin/dense/0/sparse"
seed colmap_bin "$b/cameras.bin"
for f in images points3D; do
  [ -f "$b/$f.bin" ] && head -c 20000 "$b/$f.bin" >"fuzz/corpus/colmap_bin/seed-$f.bin"
done
seed re10k "$real/realestate10k/0bf152ef84195293.txt"
seed ply "$fx"/*.ply
seed depth_bin "$fx"/depth_*.bin
if [ -f "$real/waymo/pvps_data_one_frame.tfrecord" ]; then
  mkdir -p fuzz/corpus/tfrecord fuzz/corpus/waymo_proto
  head -c 65536 "$real/waymo/pvps_data_one_frame.tfrecord" >fuzz/corpus/tfrecord/seed-head
  # The first record's payload starts after its 12-byte header (`|| true`: SIGPIPE).
  { tail -c +13 "$real/waymo/pvps_data_one_frame.tfrecord" | head -c 65536; } \
    >fuzz/corpus/waymo_proto/seed-frame-head || true
fi
seed_text pincam a.pincam '256 192 211.5 211.6 127.25 95.75\n'
seed_text traj a.traj '1.0 0.1 0.2 0.3 1 2 3\n2.0 0 0 0 4 5 6\n'
seed_text cam_txt cam.txt 'extrinsic\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n\nintrinsic\n500 0 320\n0 500 240\n0 0 1\n\n0.5 0.01 192 2.4\n'
# PNG16 / EXR / JPEG seeds come from the layout writers: one small synthetic scene each.
gen="$base-fuzz/seed-layouts"
if [ ! -d "$gen/habitat" ]; then
  mkdir -p "$gen"
  bin="$base/debug/geloc"
  [ -x "$bin" ] || (CARGO_TARGET_DIR="$base" cargo build -q --bin geloc) || true
  if [ -x "$bin" ]; then
    for l in co3d scannetpp habitat; do
      "$bin" synth --layout "$l" --scenes 1 --out "$gen/$l" >/dev/null 2>&1 || true
    done
  fi
fi
pick() { find "$gen" -type f -name "$1" 2>/dev/null | sort | head -n "$2"; }
mapfile -t pngs < <(pick '*.png' 3)
mapfile -t jpgs < <(pick '*.jpg' 2)
mapfile -t exrs < <(pick '*.exr' 2)
seed png16 "${pngs[@]}"
seed image_rgb "${jpgs[@]}" "${pngs[@]}"
seed exr "${exrs[@]}"

mkdir -p fuzz/artifacts
summary=fuzz/artifacts/summary.txt
: >"$summary"
status=0
cd fuzz
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  log="artifacts/$t/last-run.log"
  echo "== $t: ${seconds}s" >&2
  rc=0
  # The binary cargo fuzz built (`cargo fuzz run` would rebuild first).
  "$bindir/$t" -artifact_prefix="artifacts/$t/" -max_total_time="$seconds" -max_len=65536 \
    -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 "corpus/$t" >"$log" 2>&1 || rc=$?
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)"
  rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)"
  files="$(find "corpus/$t" -type f | wc -l)"
  if [ "$rc" = 0 ]; then verdict=ok; else
    verdict="CRASH (exit $rc; see fuzz/$log)"
    status=1
  fi
  printf '%-14s %10s execs %8s exec/s %6s corpus  %s\n' "$t" "${execs:-?}" "${rate:-?}" \
    "$files" "$verdict" | tee -a "$root/$summary"
done
exit "$status"
