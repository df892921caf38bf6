#!/usr/bin/env bash
# Peak resident memory of `geloc ingest`, `geloc pairs mine` and `geloc build` for 10 vs 100
# synthetic scenes (the same scenes, first 10 vs all 100): streaming stages must not grow with
# dataset size (issue 11: growth < 10 %). Peak RSS is GNU time's "Maximum resident set size"
# (`/usr/bin/time -v`; Debian's `time` package is installed if missing).
#
# Usage: bash scripts/mem_rss.sh [--layout L] [--frames F] [--width W] [--height H]
#                                [--rounds R] [--keep]
#        (defaults: co3d, 8 frames per scene, 512x384 images: smaller CO3D views serve no
#        training bucket, and build would then write nothing; 3 rounds: each stage runs R
#        times per dataset size and the table shows the median peak, since the peak of a
#        multi-threaded run varies with thread timing from run to run)
# Env:   CARGO_TARGET_DIR (default ~/.cache/geloc/target); GELOC_MEM_PROFILE (default dev:
#        peak RSS does not depend on the optimisation level much, and the dev build is the one
#        the tests use); GELOC_MEM_THREADS (default 2) for ingest --threads and rayon;
#        GELOC_BIN: measure this geloc binary instead of building one.
# Output: a table stage | 10 scenes | 100 scenes | growth (medians), and exit 1 when ingest
# or build grows by 10 % or more (pairs mine is reported, not gated).
set -euo pipefail
ROOT="$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
PROFILE="${GELOC_MEM_PROFILE:-dev}"
THREADS="${GELOC_MEM_THREADS:-2}"
export RAYON_NUM_THREADS="$THREADS"
layout=co3d frames=8 width=512 height=384 keep=0 rounds=3
while [ $# -gt 0 ]; do
  case "$1" in
    --layout) layout="$2"; shift 2 ;;
    --frames) frames="$2"; shift 2 ;;
    --width) width="$2"; shift 2 ;;
    --height) height="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --keep) keep=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done

if [ ! -x /usr/bin/time ]; then
  echo "installing GNU time (Debian package 'time')" >&2
  (apt-get update -qq && apt-get install -y -qq time) >&2
fi
if [ -n "${GELOC_BIN:-}" ]; then
  geloc="$GELOC_BIN"
else
  (cd "$ROOT" && cargo build --quiet --profile "$PROFILE" --bin geloc)
  dir="$PROFILE"; [ "$PROFILE" = dev ] && dir=debug
  geloc="$CARGO_TARGET_DIR/$dir/geloc"
fi

work="$(mktemp -d)"
[ "$keep" = 1 ] || trap 'rm -rf "$work"' EXIT
echo "work dir: $work; layout $layout, $frames frames/scene, ${width}x${height}, $THREADS threads, $rounds rounds"

# One synthesis of 100 scenes; the 10-scene dataset is its first 10 scenes (--scenes on ingest).
"$geloc" synth --layout "$layout" --scenes 100 --frames "$frames" --width "$width" \
  --height "$height" --out "$work/raw" >/dev/null

# peak_kb LABEL OUTDIR CMD...: run CMD under GNU time $rounds times (OUTDIR removed before
# each round: every round does the whole work), print the median peak RSS in KiB; the
# peaks of all rounds go to $work/LABEL.peaks.
peak_kb() {
  local label="$1" outdir="$2" r
  shift 2
  : >"$work/$label.peaks"
  for r in $(seq "$rounds"); do
    rm -rf "$outdir"
    /usr/bin/time -v -o "$work/$label.time" "$@" >"$work/$label.out" 2>"$work/$label.err" || {
      echo "$label failed:" >&2
      tail -n 20 "$work/$label.err" >&2
      exit 2
    }
    sed -n 's/^[[:space:]]*Maximum resident set size (kbytes): //p' "$work/$label.time" \
      >>"$work/$label.peaks"
  done
  sort -n "$work/$label.peaks" | awk '{v[NR] = $1} END {print v[int((NR + 1) / 2)]}'
}

declare -A rss
scene_list() { # first N scene ids, as ingest lists them
  "$geloc" ingest --dataset "$layout" --root "$work/raw" --dry-run --json 2>/dev/null \
    | python3 -c 'import json,sys; print(",".join(s["scene"] for s in json.load(sys.stdin)["scenes"][:int(sys.argv[1])]))' "$1"
}
for n in 10 100; do
  scenes="$(scene_list "$n")"
  count="$(echo "$scenes" | tr ',' '\n' | grep -c .)"
  [ "$count" = "$n" ] || { echo "expected $n scenes, found $count" >&2; exit 2; }
  s="$work/store-$n" p="$work/pairs-$n" t="$work/shards-$n"
  rss[ingest,$n]="$(peak_kb "ingest-$n" "$s" "$geloc" ingest --dataset "$layout" \
    --root "$work/raw" --scenes "$scenes" --out "$s" --threads "$THREADS" --quiet)"
  rss[pairs,$n]="$(peak_kb "pairs-$n" "$p" "$geloc" pairs mine --store "$s" --out "$p")"
  rss[build,$n]="$(peak_kb "build-$n" "$t" "$geloc" build --store "$s" \
    --pairs "$p/$layout.parquet" --out "$t")"
  views="$(sed -n 's/.*: \([0-9]*\) views in .*/\1/p' "$work/ingest-$n.out")"
  echo "$n scenes: $views views, store $(du -sh "$s" | cut -f1), shards $(du -sh "$t" | cut -f1)"
  for st in ingest pairs build; do
    echo "  $st peaks (KiB, $rounds rounds): $(tr '\n' ' ' <"$work/$st-$n.peaks")"
  done
done

status=0
printf '\n| stage | peak RSS, 10 scenes | peak RSS, 100 scenes | growth |\n|---|---|---|---|\n'
for st in ingest pairs build; do
  a="${rss[$st,10]}" b="${rss[$st,100]}"
  python3 -c "a, b = $a, $b; print(f'| $st | {a / 1024:.1f} MiB | {b / 1024:.1f} MiB | {(b - a) / a * 100:+.1f} % |')"
  # The gate of issue 11 is on ingest and build; pairs mine is reported.
  [ "$st" = pairs ] || python3 -c "import sys; sys.exit(0 if ($b - $a) / $a < 0.10 else 1)" \
    || status=1
done
exit "$status"
