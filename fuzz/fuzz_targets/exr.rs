//! Fuzz target: `formats::exr::decode_exr_depth` (single-channel EXR depth; decoder panics are contained). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    common::contained_panics_are_errors();
    let _ = geloc_ingest::formats::exr::decode_exr_depth(data, &common::limits());
});
