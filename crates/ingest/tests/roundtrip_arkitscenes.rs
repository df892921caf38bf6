#![allow(clippy::unwrap_used, clippy::expect_used)]
//! ARKitScenes round trip: `geloc_layouts` writer (sensor-orientation PNGs, mm depth, pincam
//! with +-0.001 s names, traj samples around each frame, all four sky directions) ->
//! arkitscenes adapter -> upright views equal to the ground truth (K 1e-6 px, pose 1e-9,
//! depth 0.5 mm), cross-frame consistency, bad input.

mod common;

use std::path::Path;

use common::{compare_scene as compare, cross_frame, read_scene, try_read_scene};
use geloc_ingest::adapter::Adapter;
use geloc_ingest::adapters::arkitscenes::ArkitScenes;
use geloc_ingest::Limits;
use geloc_layouts::layouts::arkitscenes::{fold, video_id};
use geloc_layouts::LayoutSpec;

fn write_layout(dir: &Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: Some(128), height: Some(96), seed: 9 };
    geloc_layouts::get("arkitscenes").unwrap().write(&spec, dir).unwrap();
}

#[test]
fn arkitscenes_round_trip_all_sky_directions() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 4, 5);
    let a = ArkitScenes;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    assert_eq!(scenes.len(), 4);
    for s in &scenes {
        let r = read_scene(&a, s);
        assert!(r.skips.is_empty(), "{:?}", r.skips);
        let m = compare(dir.path(), &s.name, &r.views);
        let (med, n) = cross_frame(&r.views);
        println!(
            "arkitscenes {}: {} frames, max |dK| = {:.3e} px, max |dpose| = {:.3e}, depth max abs = \
             {:.3e} m over {} px, valid mismatches {}, cross-frame median rel = {:.3e} over {} px",
            s.name, m.frames, m.k_px, m.pose, m.depth_abs, m.depth_pixels, m.valid_mismatch, med, n
        );
        assert!(m.k_px < 1e-6, "K {}", m.k_px);
        assert!(m.pose < 1e-9, "pose {}", m.pose);
        assert!(m.depth_abs <= 0.5e-3 + 1e-6, "depth {}", m.depth_abs);
        assert_eq!(m.valid_mismatch, 0);
        assert!(m.depth_pixels > 1000);
        assert!(n > 100, "cross-frame samples {n}");
        assert!(med < 1e-3, "cross-frame median {med}");
        assert!(r.views.iter().all(|v| v.metric && (v.width, v.height) == (128, 96)));
    }
}

#[test]
fn arkitscenes_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 1, 6);
    let a = ArkitScenes;
    let scene = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(0);
    let vid = video_id(0);
    let vdir = dir.path().join("raw").join(fold(0)).join(vid.to_string());
    let ts = |i: usize| format!("{:.3}", geloc_layouts::layouts::arkitscenes::timestamp(i));
    // 0: pincam missing (all three candidate names); 1: truncated depth; 3: corrupt PNG;
    // 4: depth of the wrong size.
    for c in ["99.999", "100.000", "100.001"] {
        std::fs::remove_file(vdir.join(format!("lowres_wide_intrinsics/{vid}_{c}.pincam"))).ok();
    }
    let d1 = vdir.join(format!("lowres_depth/{vid}_{}.png", ts(1)));
    let b = std::fs::read(&d1).unwrap();
    std::fs::write(&d1, &b[..b.len() / 2]).unwrap();
    std::fs::write(vdir.join(format!("lowres_wide/{vid}_{}.png", ts(3))), b"\x89PNG\r\n\x1a\nxx")
        .unwrap();
    let small = geloc_ingest::formats::png16::Gray16 { width: 3, height: 2, data: vec![1000; 6] };
    let mut buf = Vec::new();
    geloc_ingest::formats::png16::encode_png16(&mut buf, &small).unwrap();
    std::fs::write(vdir.join(format!("lowres_depth/{vid}_{}.png", ts(4))), buf).unwrap();
    // 5: outside the trajectory (drop its two samples).
    let traj = std::fs::read_to_string(vdir.join("lowres_wide.traj")).unwrap();
    let kept: Vec<&str> = traj.lines().take(10).collect();
    std::fs::write(vdir.join("lowres_wide.traj"), kept.join("\n") + "\n").unwrap();
    let r = read_scene(&a, &scene);
    let reasons: Vec<_> = r.skips.iter().map(|s| (s.frame_id.clone().unwrap(), s.reason)).collect();
    println!("arkitscenes bad input skips: {reasons:?}");
    assert_eq!(
        reasons,
        [
            (ts(0), "missing_intrinsics"),
            (ts(1), "bad_depth"),
            (ts(3), "bad_image"),
            (ts(4), "depth_size_mismatch"),
            (ts(5), "invalid_pose"),
        ]
    );
    assert!(r.skips[1].detail.contains(&format!("{vid}_{}.png", ts(1))));
    assert_eq!(r.views.len(), 1);
    // A NaN in the trajectory: the scene fails naming the file.
    std::fs::write(vdir.join("lowres_wide.traj"), "100.0 nan 0 0 0 0 0\n").unwrap();
    let e = try_read_scene(&a, &scene).err().unwrap().to_string();
    assert!(e.contains("lowres_wide.traj"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    assert!(a.list_scenes(empty.path(), &Limits::default()).is_err());
}

/// The upstream bug this adapter fixes: for a `Left` video (rotated 90 deg clockwise) DUSt3R
/// builds K from `[h, w, fy, fx, cy, cx]`, so its new cx is the sensor's `cy` where the exact
/// value is `H_s - 1 - cy` (an error of |H_s - 1 - 2 cy| px).
#[test]
fn arkitscenes_rotation_principal_point_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 2, 2);
    let a = ArkitScenes;
    let scene = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(1);
    assert_eq!(scene.name, format!("Validation/{}", video_id(1))); // sky direction Left
    let v = read_scene(&a, &scene).views.remove(0);
    let pin = dir.path().join(format!(
        "raw/Validation/{}/lowres_wide_intrinsics/{}_100.000.pincam",
        video_id(1),
        video_id(1)
    ));
    let p: Vec<f64> = std::fs::read_to_string(pin)
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    let (hs, cx_s, cy_s) = (p[1], p[4], p[5]);
    // Exact (geloc): cx' = H_s - 1 - cy_s, cy' = cx_s. DUSt3R: cx' = cy_s, cy' = cx_s.
    assert!((v.intrinsics.cx - (hs - 1.0 - cy_s)).abs() < 1e-12);
    assert!((v.intrinsics.cy - cx_s).abs() < 1e-12);
    let dust3r_err = (v.intrinsics.cx - cy_s).abs();
    println!("arkitscenes Left: DUSt3R principal-point error would be {dust3r_err:.3} px");
    assert!(dust3r_err > 0.1, "fixture should exercise the bug ({dust3r_err})");
}
