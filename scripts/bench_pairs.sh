#!/usr/bin/env bash
# Benchmark pair mining (crates/pairs): pairs scored per second on one core (brute force over a
# 200-view scene), and total mining time with the default pruned configuration for synthetic
# drive scenes of 100, 1,000 and 10,000 views (64x48 images), with the growth exponent
# log(t2/t1)/log(n2/n1) between sizes (1 = linear).
#
# Usage: bash scripts/bench_pairs.sh [--threads T] [--width W] [--height H] [N ...]
#        (default sizes 100 1000 10000; T = 0 uses every core)
# Env:   CARGO_TARGET_DIR (default ~/.cache/geloc/target), GELOC_BENCH_PROFILE (default release).
set -euo pipefail
ROOT="$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
PROFILE="${GELOC_BENCH_PROFILE:-release}"
args=("$@")
has_size=0
prev=""
for a in "$@"; do
  [[ "$a" =~ ^[0-9]+$ && ! "$prev" =~ ^--(threads|width|height)$ ]] && has_size=1
  prev="$a"
done
[ "$has_size" = 1 ] || args+=(100 1000 10000)
(cd "$ROOT" && cargo build --quiet --profile "$PROFILE" -p geloc-pairs --example bench_mine)
dir="$PROFILE"; [ "$PROFILE" = dev ] && dir=debug
echo "cpu: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
"$CARGO_TARGET_DIR/$dir/examples/bench_mine" "${args[@]}"
