#!/usr/bin/env bash
# The main job on embedded synthetic data. Grows into `geloc demo` as stages land.
#
# For now: build geloc (release) and render one small synthetic scene per camera rig with
# exact ground truth (RGB PNG, 16-bit mm depth PNG, f32 depth EXR, per-frame K and
# world_from_cam JSON, scene.json) into OUT/<rig>. Usage: bash scripts/main_job.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
out="${1:-out/main_job}"
cargo build --release --locked
geloc="$CARGO_TARGET_DIR/release/geloc"
"$geloc" --version
for rig in orbit indoor drive scattered walk stereo; do
  rm -rf "${out:?}/$rig"
  "$geloc" synth --rig "$rig" --frames 8 --width 320 --height 240 --seed 1 --out "$out/$rig"
done
echo
echo "main job done: one synthetic scene per rig under $out/<rig>/"
echo "  (scene.json, rgb/, depth_mm/, depth_exr/, cameras/ for each of:" \
  "orbit indoor drive scattered walk stereo)"
