//! Fuzz target: `formats::float3::parse_float3` (LMB Freiburg .float3). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = geloc_ingest::formats::float3::parse_float3(data, &common::limits());
});
