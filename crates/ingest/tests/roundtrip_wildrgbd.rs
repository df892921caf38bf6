#![allow(clippy::unwrap_used, clippy::expect_used)]
//! WildRGB-D: synthetic orbit scenes written in the raw layout (geloc-layouts) and read back by
//! the adapter equal the ground truth (depth within the 1 mm PNG quantisation); masks as an
//! option; DUSt3R's split; bad input.

mod common;

use common::*;
use geloc_ingest::adapter::Registry;
use geloc_ingest::adapters::wildrgbd::{dust3r_split, WildRgbd};
use geloc_ingest::Limits;
use geloc_layouts::LayoutSpec;

fn write(root: &std::path::Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: None, height: None, seed: 21 };
    geloc_layouts::get("wildrgbd").unwrap().write(&spec, root).unwrap();
}

#[test]
fn round_trip_and_cross_frame_consistency() {
    let dir = tmp();
    write(dir.path(), 3, 6);
    let ad = Registry::builtin().get("wildrgbd").unwrap();
    assert!(ad.metric() && ad.has_depth());
    let scenes = ingest(ad, dir.path());
    let names: Vec<&str> = scenes.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(names, vec!["bowl/scene_000", "bowl/scene_002", "cup/scene_001"]);
    let mut m = Maxima::default();
    let mut worst_cross = 0.0f64;
    for (name, views, skips) in &scenes {
        assert!(skips.is_empty(), "{skips:?}");
        compare(views, &ground_truth(dir.path(), name), &mut m);
        assert_eq!(m.valid_mismatch, 0, "validity differs");
        let (med, n) = cross_frame(views);
        assert!(n > 100, "{n}");
        worst_cross = worst_cross.max(med);
        let (bad, _) = cross_frame(&with_inverted_poses(views));
        assert!(bad > 1e-2, "inverted poses must be caught ({bad})");
    }
    eprintln!(
        "wildrgbd: {} views, max |K| err {:.2e} px, max pose err {:.2e}, depth max abs {:.2e} m \
         (mm PNG), cross-frame median rel err (worst scene) {:.2e}",
        m.frames, m.k_px, m.pose, m.depth_abs, worst_cross
    );
    assert!(m.k_px < 1e-6 && m.pose < 1e-9, "{m:?}");
    assert!(m.depth_abs <= 0.0005 + 1e-6, "mm quantisation: {}", m.depth_abs);
    assert!(worst_cross < 2e-3, "{worst_cross}");
}

#[test]
fn masks_and_split() {
    let dir = tmp();
    write(dir.path(), 3, 2);
    let (full, _) = ingest_scene(&WildRgbd::default(), dir.path(), "bowl/scene_000").unwrap();
    let (masked, _) = ingest_scene(&WildRgbd::masked(), dir.path(), "bowl/scene_000").unwrap();
    let a = full[0].depth.as_ref().unwrap();
    let b = masked[0].depth.as_ref().unwrap();
    assert!(b.valid_count() > 0 && b.valid_count() < a.valid_count());
    assert!(a.data().iter().zip(b.data()).all(|(x, y)| *y == 0.0 || x == y));
    let (train, test) = dust3r_split(&dir.path().join("bowl"), &Limits::default()).unwrap();
    assert_eq!(train, vec!["scene_002"]);
    assert_eq!(test, vec!["scene_000"]);
}

#[test]
fn bad_input_is_skipped_or_fails_naming_the_file() {
    let dir = tmp();
    let root = dir.path();
    write(root, 1, 7);
    let ad = Registry::builtin().get("wildrgbd").unwrap();
    let sc = "bowl/scene_000";
    let s = root.join("bowl/scenes/scene_000");
    // 0: missing image; 1: truncated PNG; 2: depth of the wrong size; 3: 8-bit depth PNG;
    // 4: non-orthonormal pose; 5: missing depth.
    std::fs::remove_file(s.join("rgb/00000.png")).unwrap();
    let b = std::fs::read(s.join("rgb/00001.png")).unwrap();
    std::fs::write(s.join("rgb/00001.png"), &b[..b.len() / 2]).unwrap();
    std::fs::copy(s.join("masks/00002.png"), s.join("depth/00003.png")).unwrap();
    let small = {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, 4, 3);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        enc.write_header().unwrap().write_image_data(&[0u8; 24]).unwrap();
        out
    };
    std::fs::write(s.join("depth/00002.png"), small).unwrap();
    let poses = std::fs::read_to_string(s.join("cam_poses.txt")).unwrap();
    let mut lines: Vec<String> = poses.lines().map(str::to_owned).collect();
    let mut t: Vec<String> = lines[4].split(' ').map(str::to_owned).collect();
    t[1] = format!("{}", t[1].parse::<f64>().unwrap() * 2.0 + 0.5);
    lines[4] = t.join(" ");
    std::fs::write(s.join("cam_poses.txt"), lines.join("\n")).unwrap();
    std::fs::remove_file(s.join("depth/00005.png")).unwrap();
    let (views, skips) = ingest_scene(ad, root, sc).unwrap();
    let reasons: Vec<(&str, &str)> =
        skips.iter().map(|k| (k.frame_id.as_deref().unwrap(), k.reason)).collect();
    assert_eq!(
        reasons,
        vec![
            ("00000", "missing_image"),
            ("00001", "bad_image"),
            ("00002", "depth_size_mismatch"),
            ("00003", "bad_depth"),
            ("00004", "invalid_pose"),
            ("00005", "missing_depth"),
        ]
    );
    assert!(skips[3].detail.contains("00003.png"), "{}", skips[3].detail);
    assert!(skips[4].detail.contains("cam_poses.txt"), "{}", skips[4].detail);
    assert_eq!(views.len(), 1);
    // Scene-level files: a corrupt pose table or missing intrinsics fail the scene naming it.
    std::fs::write(s.join("cam_poses.txt"), "0 1 2 3\n").unwrap();
    let e = ingest_scene(ad, root, sc).unwrap_err();
    assert!(e.to_string().contains("cam_poses.txt") && e.to_string().contains("line 1"), "{e}");
    std::fs::write(s.join("cam_poses.txt"), poses).unwrap();
    std::fs::remove_file(s.join("metadata")).unwrap();
    let e = ingest_scene(ad, root, sc).unwrap_err();
    assert!(e.to_string().contains("metadata"), "{e}");
    std::fs::write(s.join("metadata"), "{\"K\": [1, 0, 0, 0, 1, 0, 0, 0, 1], \"w\": 4}").unwrap();
    let e = ingest_scene(ad, root, sc).unwrap_err();
    assert!(e.to_string().contains("metadata") && e.to_string().contains("\"h\""), "{e}");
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

/// DUSt3R's processed layout (`<cat>/<seq>/{rgb/*.jpg, depth/*.png, masks/*.png,
/// metadata/*.npz}`), built here from the raw layout without crop or rescale.
#[test]
fn dust3r_processed_layout() {
    use std::io::Write;
    let dir = tmp();
    let raw = dir.path().join("raw");
    write(&raw, 1, 3);
    let sc = "bowl/scene_000";
    let gt = ground_truth(&raw, sc);
    let src = raw.join("bowl/scenes/scene_000");
    let out = dir.path().join("processed/bowl/scene_000");
    for sub in ["rgb", "depth", "masks", "metadata"] {
        std::fs::create_dir_all(out.join(sub)).unwrap();
    }
    for g in &gt {
        let id = &g.frame_id;
        let img =
            image::load_from_memory(&std::fs::read(src.join(format!("rgb/{id}.png"))).unwrap())
                .unwrap()
                .to_rgb8();
        let mut jpg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 75)
            .encode(&img, img.width(), img.height(), image::ExtendedColorType::Rgb8)
            .unwrap();
        std::fs::write(out.join(format!("rgb/{id}.jpg")), jpg).unwrap();
        for sub in ["depth", "masks"] {
            std::fs::copy(src.join(format!("{sub}/{id}.png")), out.join(format!("{sub}/{id}.png")))
                .unwrap();
        }
        let k = [g.k[0], 0.0, g.k[2], 0.0, g.k[1], g.k[3], 0.0, 0.0, 1.0];
        let p: Vec<f64> = (0..16).map(|i| g.world_from_cam[(i / 4, i % 4)]).collect();
        let f = std::fs::File::create(out.join(format!("metadata/{id}.npz"))).unwrap();
        let mut zw = zip::ZipWriter::new(f);
        let opt = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        zw.start_file("camera_intrinsics.npy", opt).unwrap();
        zw.write_all(&npy_f8("(3, 3)", &k)).unwrap();
        zw.start_file("camera_pose.npy", opt).unwrap();
        zw.write_all(&npy_f8("(4, 4)", &p)).unwrap();
        zw.finish().unwrap();
    }
    let ad = Registry::builtin().get("wildrgbd").unwrap();
    let root = dir.path().join("processed");
    let names: Vec<String> =
        ad.list_scenes(&root, &Limits::default()).unwrap().into_iter().map(|s| s.name).collect();
    assert_eq!(names, vec![sc]);
    let (views, skips) = ingest_scene(ad, &root, sc).unwrap();
    assert!(skips.is_empty(), "{skips:?}");
    let mut m = Maxima::default();
    compare(&views, &gt, &mut m);
    assert_eq!(m.valid_mismatch, 0, "validity differs");
    eprintln!(
        "wildrgbd (DUSt3R processed): {} views, max |K| err {:.2e}, pose {:.2e}, depth {:.2e} m",
        m.frames, m.k_px, m.pose, m.depth_abs
    );
    assert!(m.k_px < 1e-9 && m.pose < 1e-9 && m.depth_abs <= 0.0005 + 1e-6, "{m:?}");
}
