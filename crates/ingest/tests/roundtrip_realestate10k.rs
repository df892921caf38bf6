#![allow(clippy::unwrap_used, clippy::expect_used)]
//! RealEstate10K: synthetic walk-throughs written as camera files + extracted frames
//! (geloc-layouts) and read back by the adapter: K and poses equal the ground truth, no depth
//! is delivered unless a user-supplied depth folder is given, and then it is flagged external
//! and never metric.

mod common;

use std::path::Path;

use common::*;
use geloc_ingest::adapter::{Adapter, DepthSource, Registry};
use geloc_ingest::adapters::realestate10k::RealEstate10K;
use geloc_layouts::LayoutSpec;

fn write(root: &Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: None, height: None, seed: 8 };
    geloc_layouts::get("realestate10k").unwrap().write(&spec, root).unwrap();
}

/// A little-endian f32 `.npy` (format 1.0) of shape (h, w).
fn npy_f32(h: usize, w: usize, v: &[f32]) -> Vec<u8> {
    let mut dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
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

#[test]
fn round_trip_without_depth() {
    let dir = tmp();
    write(dir.path(), 2, 6);
    let ad = Registry::builtin().get("realestate10k").unwrap();
    assert!(!ad.metric() && !ad.has_depth());
    let scenes = ingest(ad, dir.path());
    assert_eq!(scenes.len(), 2);
    let mut m = Maxima::default();
    for (name, views, skips) in &scenes {
        assert!(skips.is_empty(), "{skips:?}");
        assert!(views.iter().all(|v| v.depth.is_none()
            && v.depth_source == DepthSource::None
            && !v.has_depth
            && !v.metric));
        let mut gt = ground_truth(dir.path(), name);
        gt.iter_mut().for_each(|g| g.depth = None);
        compare(views, &gt, &mut m);
        assert_eq!(m.valid_mismatch, 0, "validity differs");
    }
    eprintln!(
        "realestate10k: {} views, max |K| err {:.2e} px, max pose err {:.2e}, no depth",
        m.frames, m.k_px, m.pose
    );
    assert!(m.k_px < 1e-6 && m.pose < 1e-9, "{m:?}");
}

#[test]
fn external_depth_folder() {
    let dir = tmp();
    let root = dir.path().join("re10k");
    write(&root, 1, 6);
    let depth_root = dir.path().join("predicted");
    let scene = "train/5e10000000000000";
    let gt = ground_truth(&root, scene);
    for (i, g) in gt.iter().enumerate() {
        let d = depth_root.join(scene);
        std::fs::create_dir_all(&d).unwrap();
        let data = g.depth.as_ref().unwrap();
        let (w, h) = (g.width as usize, g.height as usize);
        match i {
            // Frame 1 as a float EXR, frame 5 missing, frame 4 of the wrong size.
            1 => std::fs::write(
                d.join(format!("{}.exr", g.frame_id)),
                geloc_ingest::formats::exr::encode_exr_depth(w, h, data, false).unwrap(),
            )
            .unwrap(),
            4 => std::fs::write(d.join(format!("{}.npy", g.frame_id)), npy_f32(2, 3, &[1.0; 6]))
                .unwrap(),
            5 => {}
            _ => {
                std::fs::write(d.join(format!("{}.npy", g.frame_id)), npy_f32(h, w, data)).unwrap()
            }
        }
    }
    let ad = RealEstate10K::with_external_depth(&depth_root);
    assert!(ad.has_depth());
    let (views, skips) = ingest_scene(&ad, &root, scene).unwrap();
    let reasons: Vec<&str> = skips.iter().map(|s| s.reason).collect();
    assert_eq!(reasons, vec!["depth_size_mismatch", "missing_depth"]);
    assert_eq!(skips[1].frame_id.as_deref(), Some(gt[5].frame_id.as_str()));
    assert!(skips[0].detail.contains(".npy"), "{}", skips[0].detail);
    assert!(views
        .iter()
        .all(|v| v.depth_source == DepthSource::External && v.has_depth && !v.metric));
    let gt4: Vec<GtFrame> = gt.iter().take(4).cloned().collect();
    let mut m = Maxima::default();
    compare(&views, &gt4, &mut m);
    assert_eq!(m.valid_mismatch, 0, "validity differs");
    let (med, n) = cross_frame(&views);
    eprintln!(
        "realestate10k + external depth: {} views, depth max abs {:.2e}, cross-frame median rel \
         err {:.2e} ({n} samples)",
        m.frames, m.depth_abs, med
    );
    assert_eq!(m.depth_abs, 0.0, "f32 npy / EXR depth is exact");
    assert!(n > 100 && med < 1e-3, "{med}");
    let (bad, _) = cross_frame(&with_inverted_poses(&views));
    assert!(bad > 1e-2, "inverted poses must be caught ({bad})");
}

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn png(w: u32, h: u32) -> Vec<u8> {
    let mut b = Vec::new();
    let mut enc = png::Encoder::new(&mut b, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.write_header().unwrap().write_image_data(&vec![90u8; (w * h * 3) as usize]).unwrap();
    b
}

/// ReLoc3R's layout, with the npz written by numpy (tests/fixtures/make_re10k_pairs.py).
#[test]
fn reloc3r_metadata_pairs_layout() {
    use geloc_ingest::adapters::realestate10k::read_metadata_pairs;
    let dir = tmp();
    let root = dir.path();
    std::fs::copy(fixture("re10k_test_metadata_pairs.npz"), root.join("test_metadata_pairs.npz"))
        .unwrap();
    let pairs =
        read_metadata_pairs(&root.join("test_metadata_pairs.npz"), &Default::default()).unwrap();
    assert_eq!(pairs.len(), 3);
    assert_eq!(pairs[0].images[1].0, "aaaa000000000000/00001.png");
    let clips = ["aaaa000000000000", "bbbb000000000000"];
    for (c, n) in [(0usize, 3usize), (1, 2)] {
        for f in 0..n {
            let d = root.join("images").join(clips[c]);
            std::fs::create_dir_all(&d).unwrap();
            if (c, f) != (1, 1) {
                std::fs::write(d.join(format!("{f:05}.png")), png(64, 36)).unwrap();
            }
        }
    }
    let ad = Registry::builtin().get("realestate10k").unwrap();
    let names: Vec<String> =
        ad.list_scenes(root, &Default::default()).unwrap().into_iter().map(|s| s.name).collect();
    assert_eq!(names, vec!["test_pairs/aaaa000000000000", "test_pairs/bbbb000000000000"]);
    let (views, skips) = ingest_scene(ad, root, &names[0]).unwrap();
    assert!(skips.is_empty());
    let ids: Vec<&str> = views.iter().map(|v| v.frame_id.as_str()).collect();
    assert_eq!(ids, vec!["00000", "00001", "00002"], "the shared image is delivered once");
    let mut worst = (0.0f64, 0.0f64);
    for (f, v) in views.iter().enumerate() {
        // The fixture's closed form: K = diag(100 + f) with (31.5, 17.5); w2c = [Rz(0.1 f) | (f, 0, 2)].
        let k = v.intrinsics;
        for (a, b) in
            [(k.fx, 100.0 + f as f64), (k.fy, 100.0 + f as f64), (k.cx, 31.5), (k.cy, 17.5)]
        {
            worst.0 = worst.0.max((a - b).abs());
        }
        let a = 0.1 * f as f64;
        let r =
            nalgebra::Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
        let t = nalgebra::Vector3::new(f as f64, 0.0, 2.0);
        let want_r = r.transpose();
        let want_t = -(want_r * t);
        worst.1 = worst.1.max((v.world_from_cam.rotation() - want_r).abs().max());
        worst.1 = worst.1.max((v.world_from_cam.translation() - want_t).abs().max());
        assert!(v.depth.is_none() && !v.has_depth && !v.metric);
    }
    eprintln!(
        "realestate10k pairs npz: max |K| err {:.2e} px, max pose err {:.2e}",
        worst.0, worst.1
    );
    assert!(worst.0 < 1e-9 && worst.1 < 1e-9, "{worst:?}");
    let (views, skips) = ingest_scene(ad, root, &names[1]).unwrap();
    assert_eq!(views.len(), 1);
    assert_eq!(skips[0].reason, "missing_image");
    // An object (pickled) img_pairs array is refused, naming the file and the fix.
    std::fs::copy(fixture("re10k_object_metadata_pairs.npz"), root.join("test_metadata_pairs.npz"))
        .unwrap();
    let e = ad.list_scenes(root, &Default::default()).unwrap_err().to_string();
    assert!(e.contains("test_metadata_pairs.npz") && e.contains("astype(str)"), "{e}");
}
