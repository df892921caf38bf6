//! Fuzz target: `formats::cam_txt::parse_cam_txt` (MVSNet / BlendedMVS cam.txt). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = geloc_ingest::formats::cam_txt::parse_cam_txt(&common::text(data));
});
