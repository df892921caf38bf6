//! Fuzz target: the COLMAP text parsers (cameras.txt, images.txt, points3D.txt). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use geloc_ingest::formats::colmap;
    let (l, s) = (common::limits(), common::text(data));
    let _ = colmap::parse_cameras_text(&s, &l);
    let _ = colmap::parse_images_text(&s, &l);
    let _ = colmap::parse_points3d_text(&s, &l);
});
