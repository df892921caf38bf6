#!/usr/bin/env bash
# Shard benchmark (not a test): on this machine, in one run,
#  1. write throughput of the shard writer (fsync, rename, manifest) vs `cp` + fsync of the
#     same bytes: ratio = cp seconds / writer seconds (target >= 0.8); also vs a bare loop of
#     64 KiB write(2) calls + fsync of the same bytes from memory (the floor for any writer
#     that writes from user memory; GNU cp uses copy_file_range, an in-kernel copy);
#  2. random-access reads of ~20 KB records in shuffled order through the reader (mmap,
#     xxh3 verified) vs plain pread of the same byte ranges: ratio = pread seconds / reader
#     seconds (target >= 0.8).
# Medians of RUNS runs. Usage: bash scripts/bench_shard.sh [RECORDS] [RECORD_BYTES] [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
records="${1:-8192}"
size="${2:-20000}"
runs="${3:-5}"
work="$(mktemp -d "${TMPDIR:-/tmp}/geloc-bench-shard.XXXXXX")"
trap 'rm -rf "$work"' EXIT

cargo build -q --release --locked -p geloc-shard --example shard_bench
bench="$CARGO_TARGET_DIR/release/examples/shard_bench"

now() { date +%s.%N; }
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }

w_times=(); c_times=(); r_times=()
for r in $(seq "$runs"); do
  rm -rf "$work/set" "$work/copy"
  out="$("$bench" write "$work/set" "$records" "$size")"
  w_times+=("$(echo "$out" | sed -n 's/.*write_seconds=\([0-9.]*\).*/\1/p')")
  bytes="$(echo "$out" | sed -n 's/.*bytes=\([0-9]*\).*/\1/p')"
  mkdir -p "$work/copy"
  t0="$(now)"
  cp "$work"/set/*.gshd "$work/copy/"
  sync "$work"/copy/*.gshd
  t1="$(now)"
  c_times+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.6f", b - a}')")
  rm -rf "$work/raw"
  r_times+=("$("$bench" rawwrite "$work/set" "$work/raw" | sed -n 's/.*rawwrite_seconds=\([0-9.]*\).*/\1/p')")
done
w_med="$(printf '%s\n' "${w_times[@]}" | median)"
c_med="$(printf '%s\n' "${c_times[@]}" | median)"
r_med="$(printf '%s\n' "${r_times[@]}" | median)"
echo "write: $records records x $size B = $bytes bytes in shards"
calc() { awk "BEGIN {printf \"$1\", $2}"; }
echo "  writer median ${w_med}s ($(calc %.0f "$bytes / $w_med / 1e6") MB/s)"
echo "  cp+fsync median ${c_med}s ($(calc %.0f "$bytes / $c_med / 1e6") MB/s)"
echo "  write(2) loop+fsync median ${r_med}s ($(calc %.0f "$bytes / $r_med / 1e6") MB/s)"
echo "  ratio (cp seconds / writer seconds) = $(calc %.3f "$c_med / $w_med")"
echo "  ratio (write(2) loop seconds / writer seconds) = $(calc %.3f "$r_med / $w_med")"
echo "  load average: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "random read (shuffled, page cache warm, xxh3 verified):"
"$bench" read "$work/set" "$runs" 7 | tr ' ' '\n' | sed 's/^/  /'
