#![allow(clippy::unwrap_used, clippy::expect_used)]
//! StaticThings3D: synthetic stereo scenes written in the native layout (geloc-layouts) and
//! read back by the adapter equal the ground truth (f32 `.float3` K, poses and depth); both
//! passes, background masking, shared intrinsics and bad input.

mod common;

use common::*;
use geloc_ingest::adapter::{Adapter, Registry};
use geloc_ingest::adapters::staticthings3d::{Pass, StaticThings3D};
use geloc_ingest::Limits;
use geloc_layouts::LayoutSpec;

fn write(root: &std::path::Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: None, height: None, seed: 3 };
    geloc_layouts::get("staticthings3d").unwrap().write(&spec, root).unwrap();
}

#[test]
fn round_trip_both_passes_and_cross_frame_consistency() {
    let dir = tmp();
    write(dir.path(), 2, 6);
    let ad = Registry::builtin().get("staticthings3d").unwrap();
    assert!(!ad.metric() && ad.has_depth());
    let clean = ingest(ad, dir.path());
    let fin = ingest(&StaticThings3D::with_pass(Pass::Final), dir.path());
    assert_eq!(clean.len(), 2);
    assert_eq!(clean[0].0, "TRAIN/A/0000");
    let mut m = Maxima::default();
    let mut worst_cross = 0.0f64;
    for ((name, views, skips), (_, fviews, _)) in clean.iter().zip(&fin) {
        assert!(skips.is_empty(), "{skips:?}");
        assert_eq!(views[0].frame_id, "0006_left");
        assert_eq!(views[1].frame_id, "0006_right");
        // Left and right cameras share K (one intrinsics file per frame number).
        assert_eq!(views[0].intrinsics, views[1].intrinsics);
        let gt = ground_truth(dir.path(), name);
        compare(views, &gt, &mut m);
        assert_eq!(m.valid_mismatch, 0, "validity differs");
        let mut fm = Maxima::default();
        compare(fviews, &gt, &mut fm);
        assert_eq!(fm.valid_mismatch, 0, "validity differs");
        assert!(views.iter().zip(fviews).all(|(a, b)| a.rgb.bytes != b.rgb.bytes));
        assert!(fviews[0].source.to_string_lossy().contains("frames_finalpass"));
        // Scene content lies within DUSt3R's 200-unit foreground range.
        let max_fg = gt.iter().flat_map(|g| g.depth.clone().unwrap()).fold(0.0f32, f32::max);
        assert!(max_fg > 0.0 && max_fg < 200.0, "{max_fg}");
        let (med, n) = cross_frame(views);
        assert!(n > 100, "{n}");
        worst_cross = worst_cross.max(med);
        let (bad, _) = cross_frame(&with_inverted_poses(views));
        assert!(bad > 1e-2, "inverted poses must be caught ({bad})");
    }
    eprintln!(
        "staticthings3d: {} views, max |K| err {:.2e} px, max pose err {:.2e} (f32 .float3), \
         depth max abs {:.2e}, cross-frame median rel err (worst scene) {:.2e}",
        m.frames, m.k_px, m.pose, m.depth_abs, worst_cross
    );
    assert_eq!(m.k_px, 0.0, "K is the stored f32 values");
    assert!(m.pose < 1e-6, "pose within f32 rounding: {}", m.pose);
    assert_eq!(m.depth_abs, 0.0);
    assert!(worst_cross < 1e-3, "{worst_cross}");
}

#[test]
fn background_kept_on_request_and_linked_intrinsics() {
    let dir = tmp();
    write(dir.path(), 1, 2);
    // Background (depth > 200 units): zeroed by default, kept on request.
    let p = dir.path().join("depths/TRAIN/A/0000/left/0006.float3");
    let mut b = std::fs::read(&p).unwrap();
    let n = b.len();
    b[n - 4..].copy_from_slice(&1000.0f32.to_le_bytes());
    b[n - 8..n - 4].copy_from_slice(&200.5f32.to_le_bytes());
    b[n - 12..n - 8].copy_from_slice(&199.5f32.to_le_bytes());
    std::fs::write(&p, b).unwrap();
    let keep = StaticThings3D::default().keep_background();
    let (views, _) = ingest_scene(&keep, dir.path(), "TRAIN/A/0000").unwrap();
    let d = views[0].depth.as_ref().unwrap().data();
    assert_eq!(&d[d.len() - 3..], &[199.5, 200.5, 1000.0]);
    let (masked, _) = ingest_scene(&StaticThings3D::default(), dir.path(), "TRAIN/A/0000").unwrap();
    let d = masked[0].depth.as_ref().unwrap().data();
    assert_eq!(&d[d.len() - 3..], &[199.5, 0.0, 0.0]);
    // robustmvd's linked form: intrinsics/<scene>/{left,right}/<n>.float3.
    let s = dir.path().join("intrinsics/TRAIN/A/0000");
    for cam in ["left", "right"] {
        std::fs::create_dir_all(s.join(cam)).unwrap();
        std::fs::copy(s.join("0006.float3"), s.join(cam).join("0006.float3")).unwrap();
    }
    std::fs::remove_file(s.join("0006.float3")).unwrap();
    let (v2, skips) = ingest_scene(&StaticThings3D::default(), dir.path(), "TRAIN/A/0000").unwrap();
    assert!(skips.is_empty());
    assert_eq!(v2[0].intrinsics, views[0].intrinsics);
}

#[test]
fn bad_input_is_skipped_or_fails_naming_the_file() {
    let dir = tmp();
    let root = dir.path();
    write(root, 1, 10);
    let ad: &dyn Adapter = &StaticThings3D::default();
    let sc = "TRAIN/A/0000";
    let f = |rel: &str| root.join(rel).join(sc);
    // 0006_left: missing image; 0006_right: truncated PNG; 0007_left: depth of the wrong size;
    // 0007_right: NaN / negative depth (zeroed, kept); 0008_*: missing shared intrinsics;
    // 0009_left: non-orthonormal rotation; 0009_right: missing depth; 0010_left: 3D pose
    // file; 0010_right: corrupt depth header.
    std::fs::remove_file(f("frames_cleanpass").join("left/0006.png")).unwrap();
    let b = std::fs::read(f("frames_cleanpass").join("right/0006.png")).unwrap();
    std::fs::write(f("frames_cleanpass").join("right/0006.png"), &b[..b.len() - 20]).unwrap();
    let float3 = |dims: &[usize], v: &[f32]| {
        let mut b = format!("float\n{}\n", dims.len()).into_bytes();
        for d in dims {
            b.extend(format!("{d}\n").bytes());
        }
        v.iter().for_each(|x| b.extend(x.to_le_bytes()));
        b
    };
    std::fs::write(f("depths").join("left/0007.float3"), float3(&[4, 3], &[1.0; 12])).unwrap();
    let p = f("depths").join("right/0007.float3");
    let mut b = std::fs::read(&p).unwrap();
    let n = b.len();
    b[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
    b[n - 8..n - 4].copy_from_slice(&(-1.0f32).to_le_bytes());
    std::fs::write(&p, b).unwrap();
    std::fs::remove_file(f("intrinsics").join("0008.float3")).unwrap();
    let p = f("poses").join("left/0009.float3");
    let mut b = std::fs::read(&p).unwrap();
    let n = b.len();
    b[n - 64..n - 60].copy_from_slice(&3.0f32.to_le_bytes());
    std::fs::write(&p, b).unwrap();
    std::fs::remove_file(f("depths").join("right/0009.float3")).unwrap();
    std::fs::write(f("poses").join("left/0010.float3"), float3(&[2, 2, 4], &[0.0; 16])).unwrap();
    std::fs::write(f("depths").join("right/0010.float3"), b"PIEH\0\0\0\0").unwrap();

    let (views, skips) = ingest_scene(ad, root, sc).unwrap();
    let reasons: Vec<(&str, &str)> =
        skips.iter().map(|k| (k.frame_id.as_deref().unwrap(), k.reason)).collect();
    assert_eq!(
        reasons,
        vec![
            ("0006_left", "missing_image"),
            ("0006_right", "bad_image"),
            ("0007_left", "depth_size_mismatch"),
            ("0008_left", "missing_intrinsics"),
            ("0008_right", "missing_intrinsics"),
            ("0009_left", "invalid_pose"),
            ("0009_right", "missing_depth"),
            ("0010_left", "bad_pose"),
            ("0010_right", "bad_depth"),
        ]
    );
    assert!(skips[5].detail.contains("0009.float3"), "{}", skips[5].detail);
    assert!(skips[8].detail.contains("0010.float3"), "{}", skips[8].detail);
    assert_eq!(views.len(), 1);
    let d = views[0].depth.as_ref().unwrap();
    let n = d.data().len();
    assert_eq!(&d.data()[n - 2..], &[0.0, 0.0]);
    let e = ad.list_scenes(&root.join("depths"), &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("not a staticthings3d layout"), "{e}");
}

/// A little-endian f8 `.npy` (format 1.0).
fn npy_f8(shape: &str, v: &[f64]) -> Vec<u8> {
    let mut dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((dict.len() as u16).to_le_bytes());
    b.extend(dict.bytes());
    v.iter().for_each(|x| b.extend(x.to_le_bytes()));
    b
}

/// DUSt3R's processed layout, built here from the ground truth (no resize).
#[test]
fn dust3r_processed_layout() {
    use std::io::Write;
    let dir = tmp();
    let raw = dir.path().join("raw");
    write(&raw, 1, 4);
    let sc = "TRAIN/A/0000";
    let gt = ground_truth(&raw, sc);
    let out = dir.path().join("processed").join(sc);
    for g in &gt {
        let (n, cam) = g.frame_id.split_once('_').unwrap();
        let d = out.join(cam);
        std::fs::create_dir_all(&d).unwrap();
        for (pass, tag) in [("frames_cleanpass", "clean"), ("frames_finalpass", "final")] {
            let png =
                std::fs::read(raw.join(pass).join(sc).join(format!("{cam}/{n}.png"))).unwrap();
            let img = image::load_from_memory(&png).unwrap().to_rgb8();
            let mut jpg = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 80)
                .encode(&img, img.width(), img.height(), image::ExtendedColorType::Rgb8)
                .unwrap();
            std::fs::write(d.join(format!("{n}_{tag}.jpg")), jpg).unwrap();
        }
        let exr = geloc_ingest::formats::exr::encode_exr_depth(
            g.width as usize,
            g.height as usize,
            g.depth.as_ref().unwrap(),
            false,
        )
        .unwrap();
        std::fs::write(d.join(format!("{n}.exr")), exr).unwrap();
        let k = [g.k[0], 0.0, g.k[2], 0.0, g.k[1], g.k[3], 0.0, 0.0, 1.0];
        let p: Vec<f64> = (0..16).map(|i| g.world_from_cam[(i / 4, i % 4)]).collect();
        let f = std::fs::File::create(d.join(format!("{n}.npz"))).unwrap();
        let mut zw = zip::ZipWriter::new(f);
        let opt = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        zw.start_file("intrinsics.npy", opt).unwrap();
        zw.write_all(&npy_f8("(3, 3)", &k)).unwrap();
        zw.start_file("cam2world.npy", opt).unwrap();
        zw.write_all(&npy_f8("(4, 4)", &p)).unwrap();
        zw.finish().unwrap();
    }
    let root = dir.path().join("processed");
    let ad = StaticThings3D::default();
    let names: Vec<String> =
        ad.list_scenes(&root, &Limits::default()).unwrap().into_iter().map(|s| s.name).collect();
    assert_eq!(names, vec![sc]);
    let (views, skips) = ingest_scene(&ad, &root, sc).unwrap();
    assert!(skips.is_empty(), "{skips:?}");
    let mut m = Maxima::default();
    compare(&views, &gt, &mut m);
    assert_eq!(m.valid_mismatch, 0, "validity differs");
    let (fin, _) = ingest_scene(&StaticThings3D::with_pass(Pass::Final), &root, sc).unwrap();
    assert!(fin[0].source.to_string_lossy().ends_with("0006_final.jpg"));
    eprintln!(
        "staticthings3d (DUSt3R processed): {} views, max |K| err {:.2e}, pose {:.2e}, depth {:.2e}",
        m.frames, m.k_px, m.pose, m.depth_abs
    );
    assert!(m.k_px < 1e-9 && m.pose < 1e-9 && m.depth_abs == 0.0, "{m:?}");
}
