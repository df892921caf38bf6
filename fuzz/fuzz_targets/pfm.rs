//! Fuzz target: `formats::pfm::parse_pfm` (portable float map, both endiannesses). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = geloc_ingest::formats::pfm::parse_pfm(data, &common::limits());
});
