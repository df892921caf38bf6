//! Fuzz target: `formats::png16::decode_png16` (16-bit depth PNG) and the JPEG/PNG header reader. Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let l = common::limits();
    let _ = geloc_ingest::formats::png16::decode_png16(data, &l);
    let _ = geloc_ingest::formats::image_size::image_dimensions(data);
});
