#!/usr/bin/env bash
# The main job: build geloc (release) and run `geloc demo` (docs/DEMO.md) into OUT
# (default out/demo): every dataset with a layout writer and an ingest adapter is synthesized
# in its native layout, ingested, mined, planned and built into training shards.
# Usage: bash scripts/main_job.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
out="${1:-out/demo}"
cargo build --release --locked
geloc="$CARGO_TARGET_DIR/release/geloc"
"$geloc" --version
start=$(date +%s)
"$geloc" demo --out "$out" --force
echo
echo "main job done in $(( $(date +%s) - start )) s"
echo "  summary: $out/summary.json"
echo "  plan:    $out/plan/epoch-0.json"
echo "  shards:  $out/train/<dataset>/manifest.json"
if [ -f "$out/qa/report.html" ]; then
  echo "  QA report: $out/qa/report.html"
else
  echo "  QA report: not produced (the QA stage is not available yet)"
fi
