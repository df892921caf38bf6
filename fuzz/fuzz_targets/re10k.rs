//! Fuzz target: `formats::re10k::parse_re10k` (RealEstate10K camera file). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = geloc_ingest::formats::re10k::parse_re10k(&common::text(data), &common::limits());
});
