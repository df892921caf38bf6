//! Fuzz target: the COLMAP binary parsers (cameras.bin, images.bin, points3D.bin). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use geloc_ingest::formats::colmap;
    let l = common::limits();
    let _ = colmap::parse_cameras_bin(data, &l);
    let _ = colmap::parse_images_bin(data, &l);
    let _ = colmap::parse_points3d_bin(data, &l);
});
