#![allow(clippy::unwrap_used, clippy::expect_used)]
//! ScanNet++ (iPhone) round trip: `geloc_layouts` writer (COLMAP OPENCV text model, mm depth,
//! anonymisation masks) -> scannetpp adapter -> views equal to the ground truth (K 1e-6 px
//! after the -0.5 px COLMAP conversion, pose 1e-9, depth 0.5 mm, masks applied), cross-frame
//! consistency, bad input.

mod common;

use std::path::Path;

use common::{compare_scene as compare, cross_frame, read_scene, try_read_scene};
use geloc_ingest::adapter::Adapter;
use geloc_ingest::adapters::scannetpp::ScannetPp;
use geloc_ingest::Limits;
use geloc_layouts::layouts::scannetpp::scene_id;
use geloc_layouts::LayoutSpec;

fn write_layout(dir: &Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: Some(128), height: Some(96), seed: 11 };
    geloc_layouts::get("scannetpp").unwrap().write(&spec, dir).unwrap();
}

#[test]
fn scannetpp_iphone_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 2, 5);
    let a = ScannetPp;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    assert_eq!(scenes.len(), 2);
    for s in &scenes {
        let r = read_scene(&a, s);
        assert!(r.skips.is_empty(), "{:?}", r.skips);
        let m = compare(dir.path(), &s.name, &r.views);
        let (med, n) = cross_frame(&r.views);
        println!(
            "scannetpp {}: {} frames, max |dK| = {:.3e} px, max |dpose| = {:.3e}, depth max abs = \
             {:.3e} m over {} px, valid mismatches {}, cross-frame median rel = {:.3e} over {} px",
            s.name, m.frames, m.k_px, m.pose, m.depth_abs, m.depth_pixels, m.valid_mismatch, med, n
        );
        assert!(m.k_px < 1e-6, "K {}", m.k_px);
        assert!(m.pose < 1e-9, "pose {}", m.pose);
        assert!(m.depth_abs <= 0.5e-3 + 1e-6, "depth {}", m.depth_abs);
        assert_eq!(m.valid_mismatch, 0, "anonymisation mask not applied");
        assert!(m.depth_pixels > 1000);
        assert!(n > 100, "cross-frame samples {n}");
        assert!(med < 1e-3, "cross-frame median {med}");
        // The +0.5 px fix: cx is the COLMAP value minus 0.5 (DUSt3R keeps the COLMAP value).
        let v = &r.views[0];
        assert!((v.intrinsics.cx - 63.5).abs() < 1e-9, "cx {}", v.intrinsics.cx);
    }
}

#[test]
fn scannetpp_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 1, 5);
    let a = ScannetPp;
    let scene = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(0);
    let idir = dir.path().join("data").join(scene_id(0)).join("iphone");
    // 0: missing image; 1: truncated depth; 2: corrupt JPEG; 3: distorted camera.
    std::fs::remove_file(idir.join("rgb/frame_000000.jpg")).unwrap();
    let d = idir.join("depth/frame_000010.png");
    let b = std::fs::read(&d).unwrap();
    std::fs::write(&d, &b[..b.len() / 3]).unwrap();
    std::fs::write(idir.join("rgb/frame_000020.jpg"), b"\xff\xd8\xffnope").unwrap();
    let cams = std::fs::read_to_string(idir.join("colmap/cameras.txt")).unwrap();
    let fixed: Vec<String> = cams
        .lines()
        .map(|l| {
            if l.starts_with("4 ") {
                l.trim_end().replace(" 0 0 0 0", " 0.1 0 0 0")
            } else {
                l.into()
            }
        })
        .collect();
    std::fs::write(idir.join("colmap/cameras.txt"), fixed.join("\n") + "\n").unwrap();
    let r = read_scene(&a, &scene);
    let reasons: Vec<_> = r.skips.iter().map(|s| (s.frame_id.clone().unwrap(), s.reason)).collect();
    println!("scannetpp bad input skips: {reasons:?}");
    assert_eq!(
        reasons,
        [
            ("frame_000000".to_string(), "missing_image"),
            ("frame_000010".to_string(), "bad_depth"),
            ("frame_000020".to_string(), "bad_image"),
            ("frame_000030".to_string(), "distorted_camera"),
        ]
    );
    assert!(r.skips[1].detail.contains("frame_000010.png"));
    assert_eq!(r.views.len(), 1);
    // A corrupt model: the scene fails naming the file.
    std::fs::write(idir.join("colmap/images.txt"), "1 0.5 x 0 0 0 0 0 1 a.jpg\n\n").unwrap();
    let e = try_read_scene(&a, &scene).err().unwrap().to_string();
    assert!(e.contains("images.txt"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    assert!(a.list_scenes(empty.path(), &Limits::default()).is_err());
}
