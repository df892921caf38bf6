#![allow(clippy::unwrap_used, clippy::expect_used)]
//! BlendedMVS: synthetic scenes written in the native layout (geloc-layouts) and read back by
//! the adapter equal the ground truth; bad input becomes skips or errors naming the file.

mod common;

use common::*;
use geloc_ingest::adapter::Registry;
use geloc_ingest::adapters::blendedmvs::{is_validation, read_pair_txt};
use geloc_ingest::Limits;
use geloc_layouts::LayoutSpec;

fn write(root: &std::path::Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: None, height: None, seed: 11 };
    geloc_layouts::get("blendedmvs").unwrap().write(&spec, root).unwrap();
}

#[test]
fn round_trip_and_cross_frame_consistency() {
    let dir = tmp();
    write(dir.path(), 2, 6);
    let ad = Registry::builtin().get("blendedmvs").unwrap();
    assert!(!ad.metric() && ad.has_depth());
    let scenes = ingest(ad, dir.path());
    assert_eq!(scenes.len(), 2);
    let mut m = Maxima::default();
    let mut cross = Vec::new();
    for (name, views, skips) in &scenes {
        assert!(skips.is_empty(), "{skips:?}");
        // Camera 1 has DEPTH_MIN <= 0 and is still read.
        assert!(views.iter().any(|v| v.frame_id == "00000001"));
        compare(views, &ground_truth(dir.path(), name), &mut m);
        assert_eq!(m.valid_mismatch, 0, "validity differs");
        let (med, n) = cross_frame(views);
        assert!(n > 100, "{n} cross-frame samples");
        cross.push(med);
        let (bad, _) = cross_frame(&with_inverted_poses(views));
        assert!(bad > 1e-2, "the check must catch inverted poses ({bad})");
        // pair.txt is readable as a pair source and lists other views of the scene.
        let pairs = read_pair_txt(&dir.path().join(name).join("cams/pair.txt"), &Limits::default())
            .unwrap();
        assert_eq!(pairs.len(), views.len());
        assert!(pairs.iter().all(|p| p.sources.iter().all(|s| s.0 != p.reference)));
    }
    // Scene 0 is the validation scene of DUSt3R's rule, scene 1 a training one.
    assert_eq!(is_validation(&scenes[0].0), Some(true));
    assert_eq!(is_validation(&scenes[1].0), Some(false));
    let worst_cross = cross.iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "blendedmvs: {} views, max |K| err {:.2e} px, max pose err {:.2e}, depth max abs {:.2e} \
         rel {:.2e}, cross-frame median rel err (worst scene) {:.2e}",
        m.frames, m.k_px, m.pose, m.depth_abs, m.depth_rel, worst_cross
    );
    assert!(m.k_px < 1e-6 && m.pose < 1e-9, "{m:?}");
    assert_eq!(m.depth_abs, 0.0, "PFM f32 depth is exact");
    assert!(worst_cross < 1e-3, "cross-frame median {worst_cross}");
}

#[test]
fn variant_subfolders_are_scenes() {
    let dir = tmp();
    write(&dir.path().join("BlendedMVS++"), 1, 2);
    let ad = Registry::builtin().get("blendedmvs").unwrap();
    let s = ad.list_scenes(dir.path(), &Limits::default()).unwrap();
    assert_eq!(s.len(), 1);
    assert!(s[0].name.starts_with("BlendedMVS++/"), "{}", s[0].name);
    let (views, _) = ingest_scene(ad, dir.path(), &s[0].name).unwrap();
    assert_eq!(views.len(), 2);
}

#[test]
fn bad_input_is_skipped_or_fails_naming_the_file() {
    let dir = tmp();
    let root = dir.path();
    write(root, 1, 8);
    let ad = Registry::builtin().get("blendedmvs").unwrap();
    let scene = ad.list_scenes(root, &Limits::default()).unwrap()[0].name.clone();
    let s = root.join(&scene);
    // 0: missing image; 1: truncated JPEG; 2: depth of the wrong size; 3: NaN / negative
    // depth (zeroed, view kept); 4: non-orthonormal rotation; 5: missing intrinsics;
    // 6: missing depth; 7: corrupt PFM header.
    std::fs::remove_file(s.join("blended_images/00000000.jpg")).unwrap();
    let j = std::fs::read(s.join("blended_images/00000001.jpg")).unwrap();
    std::fs::write(s.join("blended_images/00000001.jpg"), &j[..j.len() / 2]).unwrap();
    std::fs::write(s.join("rendered_depth_maps/00000002.pfm"), {
        let mut b = b"Pf\n4 3\n-1.000000\n".to_vec();
        b.extend([0u8; 48]);
        b
    })
    .unwrap();
    let p3 = s.join("rendered_depth_maps/00000003.pfm");
    let mut b = std::fs::read(&p3).unwrap();
    let n = b.len();
    b[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes()); // scene 0 is little-endian
    b[n - 8..n - 4].copy_from_slice(&(-2.0f32).to_le_bytes());
    std::fs::write(&p3, b).unwrap();
    let c4 = s.join("cams/00000004_cam.txt");
    let t = std::fs::read_to_string(&c4).unwrap();
    let mut lines: Vec<String> = t.lines().map(str::to_owned).collect();
    lines[1] = lines[1]
        .split(' ')
        .map(|x| format!("{}", x.parse::<f64>().unwrap() * 1.5))
        .collect::<Vec<_>>()
        .join(" ");
    std::fs::write(&c4, lines.join("\n")).unwrap();
    let c5 = s.join("cams/00000005_cam.txt");
    let t = std::fs::read_to_string(&c5).unwrap();
    std::fs::write(&c5, &t[..t.find("intrinsic").unwrap()]).unwrap();
    std::fs::remove_file(s.join("rendered_depth_maps/00000006.pfm")).unwrap();
    std::fs::write(s.join("rendered_depth_maps/00000007.pfm"), b"P6\n1 1\n255\n\0\0\0").unwrap();

    let (views, skips) = ingest_scene(ad, root, &scene).unwrap();
    let reasons: Vec<(&str, &str)> =
        skips.iter().map(|k| (k.frame_id.as_deref().unwrap(), k.reason)).collect();
    assert_eq!(
        reasons,
        vec![
            ("00000000", "missing_image"),
            ("00000001", "bad_image"),
            ("00000002", "depth_size_mismatch"),
            ("00000004", "invalid_camera"),
            ("00000005", "bad_camera"),
            ("00000006", "missing_depth"),
            ("00000007", "bad_depth"),
        ]
    );
    for k in &skips {
        assert!(k.path.starts_with(&s), "{:?}", k.path);
        assert!(!k.detail.is_empty());
    }
    assert!(skips[1].detail.contains("00000001.jpg"), "{}", skips[1].detail);
    assert!(skips[4].detail.contains("00000005_cam.txt"), "{}", skips[4].detail);
    assert_eq!(views.len(), 1);
    let gt = ground_truth(root, &scene);
    let d = views[0].depth.as_ref().unwrap();
    let g = gt[3].depth.as_ref().unwrap();
    // The last two values of the file are the first row's last two pixels (bottom-up rows).
    let w = d.width();
    assert_eq!(d.data()[w - 1], 0.0);
    assert_eq!(d.data()[w - 2], 0.0);
    assert_eq!(d.data()[w..], g[w..]);

    // A scene without its cams folder fails naming it; a root without scenes is incompatible.
    std::fs::remove_dir_all(s.join("cams")).unwrap();
    std::fs::create_dir_all(s.join("cams_moved")).unwrap();
    let e = ad.list_scenes(root, &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("not a blendedmvs layout"), "{e}");
    std::fs::create_dir_all(s.join("cams")).unwrap();
    let e = ingest_scene(ad, root, &scene).unwrap_err();
    assert!(e.to_string().contains("cams"), "{e}");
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

/// DUSt3R's processed layout (`<PID>/{id}.jpg`, `.exr` f32 depth, `.npz` intrinsics /
/// R_cam2world / t_cam2world), built here from the raw layout's ground truth.
#[test]
fn dust3r_processed_layout() {
    use std::io::Write;
    let dir = tmp();
    let raw = dir.path().join("raw");
    write(&raw, 1, 3);
    let ad = Registry::builtin().get("blendedmvs").unwrap();
    let scene = ad.list_scenes(&raw, &Limits::default()).unwrap()[0].name.clone();
    let gt = ground_truth(&raw, &scene);
    let out = dir.path().join("processed").join(&scene);
    std::fs::create_dir_all(&out).unwrap();
    for g in &gt {
        let id = &g.frame_id;
        std::fs::copy(
            raw.join(&scene).join(format!("blended_images/{id}.jpg")),
            out.join(format!("{id}.jpg")),
        )
        .unwrap();
        let exr = geloc_ingest::formats::exr::encode_exr_depth(
            g.width as usize,
            g.height as usize,
            g.depth.as_ref().unwrap(),
            false,
        )
        .unwrap();
        std::fs::write(out.join(format!("{id}.exr")), exr).unwrap();
        let k = [g.k[0], 0.0, g.k[2], 0.0, g.k[1], g.k[3], 0.0, 0.0, 1.0];
        let m = g.world_from_cam;
        let r: Vec<f64> = (0..9).map(|i| m[(i / 3, i % 3)]).collect();
        let t = [m[(0, 3)], m[(1, 3)], m[(2, 3)]];
        let f = std::fs::File::create(out.join(format!("{id}.npz"))).unwrap();
        let mut zw = zip::ZipWriter::new(f);
        let opt = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        for (name, shape, v) in [
            ("intrinsics", "(3, 3)", &k[..]),
            ("R_cam2world", "(3, 3)", &r[..]),
            ("t_cam2world", "(3,)", &t[..]),
        ] {
            zw.start_file(format!("{name}.npy"), opt).unwrap();
            zw.write_all(&npy_f8(shape, v)).unwrap();
        }
        zw.finish().unwrap();
    }
    let root = dir.path().join("processed");
    let (views, skips) = ingest_scene(ad, &root, &scene).unwrap();
    assert!(skips.is_empty(), "{skips:?}");
    let mut m = Maxima::default();
    compare(&views, &gt, &mut m);
    assert_eq!(m.valid_mismatch, 0, "validity differs");
    eprintln!(
        "blendedmvs (DUSt3R processed): {} views, max |K| err {:.2e}, pose {:.2e}, depth {:.2e}",
        m.frames, m.k_px, m.pose, m.depth_abs
    );
    assert!(m.k_px < 1e-9 && m.pose < 1e-9 && m.depth_abs == 0.0, "{m:?}");
}
