//! Fuzz target: `formats::ply::parse_ply` (Stanford PLY meshes: ASCII, binary little and big
//! endian). Any bytes must give `Ok` or `Err`, never a panic, a hang or an allocation beyond
//! [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = geloc_ingest::formats::ply::parse_ply(data, &common::limits());
});
