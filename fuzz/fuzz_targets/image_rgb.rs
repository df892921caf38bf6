//! Fuzz target: `store::rgb::decode_rgb8` (bounded JPEG and PNG colour decoding). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use geloc_ingest::store::rgb::{decode_rgb8, RgbEncoding};
    let _ = decode_rgb8(data, RgbEncoding::Jpeg, 1 << 20);
    let _ = decode_rgb8(data, RgbEncoding::Png, 1 << 20);
});
