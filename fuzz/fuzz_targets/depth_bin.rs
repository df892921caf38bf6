//! Fuzz target: `formats::depth_bin::parse_depth_bin` (ScanNet++ iPhone depth.bin, both
//! encodings) and `formats::lz4_block::decompress_block`. Any bytes must give `Ok` or `Err`,
//! never a panic, a hang or an allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let l = common::limits();
    let _ = geloc_ingest::formats::depth_bin::parse_depth_bin(data, &[0, 1, 5], &l);
    let _ = geloc_ingest::formats::lz4_block::decompress_block(data, 192 * 256 * 2);
});
