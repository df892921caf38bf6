#!/usr/bin/env bash
# Coverage-guided fuzzing of the shard reader (fuzz/fuzz_targets/shard_reader.rs) with
# cargo-fuzz + libFuzzer, for a bounded time. Works on the stable toolchain: cargo fuzz needs
# nightly-only rustc flags (-Zsanitizer=address ...), which RUSTC_BOOTSTRAP=1 unlocks.
#
# Usage: bash scripts/fuzz.sh [SECONDS]   build, then fuzz for SECONDS (default 60)
#        bash scripts/fuzz.sh --build     build the instrumented target only
#        bash scripts/fuzz.sh --check     type-check the fuzz crate (fast; what CI runs)
# Crashes are saved under fuzz/artifacts/shard_reader/ (ignored by git).
set -euo pipefail
cd "$(dirname "$0")/.."
base="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}"
export CARGO_TARGET_DIR="$base-fuzz"

if [ "${1:-}" = "--check" ]; then
  exec cargo check --locked --manifest-path fuzz/Cargo.toml --bins
fi
if ! command -v cargo-fuzz >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked
fi
export RUSTC_BOOTSTRAP=1
cd fuzz
cargo fuzz build -O shard_reader
if [ "${1:-}" = "--build" ]; then
  exit 0
fi
seconds="${1:-60}"
corpus=corpus/shard_reader
mkdir -p "$corpus"
cp ../crates/shard/tests/golden/v1.gshd "$corpus/golden-v1.gshd"
cargo fuzz run -O shard_reader "$corpus" -- \
  -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=2048 -timeout=10
