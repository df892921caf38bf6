//! Fuzz target: `formats::pincam::parse_pincam` (ARKitScenes intrinsics). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = geloc_ingest::formats::pincam::parse_pincam(&common::text(data), &common::limits());
});
