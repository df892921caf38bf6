#![allow(clippy::unwrap_used, clippy::expect_used)]
//! ScanNet++ iPhone frames with `OPENCV` distortion (the writer's odd scenes): writer ->
//! scannetpp adapter -> undistorted views. The delivered K is checked against the rule
//! (`cv2.getOptimalNewCameraMatrix(K, D, (W, H), alpha = 1, (W, H), centerPrincipalPoint =
//! True)`, OpenCV 4.x) computed here a third time from the `cameras.txt` on disk (1e-6 px),
//! poses against the writer (1e-9), depth against the writer's nearest-neighbour remap of the
//! stored depth (and, where the remap lands on valid depth, against the exact depth of the
//! undistorted ray), cross-frame consistency, the undistorted RGB against an exact pinhole
//! render, and bad distortions.

mod common;

use std::path::Path;

use common::{compare, cross_frame, ground_truth, read_scene, try_read_scene, Maxima};
use geloc_ingest::adapter::{Adapter, RawView};
use geloc_ingest::adapters::scannetpp::ScannetPp;
use geloc_ingest::Limits;
use geloc_layouts::layouts::scannetpp::{iphone_depth_mode, scene_for, scene_id, IphoneDepth};
use geloc_layouts::layouts::scannetpp_dslr::shade;
use geloc_layouts::layouts::scannetpp_opencv::iphone_distorted;
use geloc_layouts::LayoutSpec;
use geloc_synth::primitives::Ray;
use nalgebra::{Point3, Vector3};

fn spec(scenes: usize, frames: usize) -> LayoutSpec {
    LayoutSpec { scenes, frames, width: Some(320), height: Some(240), seed: 23 }
}

fn write_layout(dir: &Path, s: &LayoutSpec) {
    geloc_layouts::get("scannetpp").unwrap().write(s, dir).unwrap();
}

/// `(w, h, [fx, fy, cx, cy] in COLMAP's pixel-edge convention, [k1, k2, p1, p2])` of camera
/// `id` in an iPhone `cameras.txt`.
fn camera_line(idir: &Path, id: u32) -> (usize, usize, [f64; 4], [f64; 4]) {
    let text = std::fs::read_to_string(idir.join("colmap/cameras.txt")).unwrap();
    let line = text.lines().find(|l| l.starts_with(&format!("{id} OPENCV "))).unwrap();
    let t: Vec<&str> = line.split_whitespace().collect();
    let f = |i: usize| t[i].parse::<f64>().unwrap();
    (
        t[2].parse().unwrap(),
        t[3].parse().unwrap(),
        [f(4), f(5), f(6), f(7)],
        [f(8), f(9), f(10), f(11)],
    )
}

/// The rule, written from OpenCV's `getOptimalNewCameraMatrix` (centred principal point,
/// alpha = 1) and `getUndistortRectangles` / `undistortPoints` (5 iterations), for the
/// pixel-centre K (`colmap - 0.5`, DUSt3R's `colmap_to_opencv_intrinsics`).
fn rule_k(w: usize, h: usize, colmap: [f64; 4], d: [f64; 4]) -> [f64; 4] {
    let [fx, fy, cx, cy] = [colmap[0], colmap[1], colmap[2] - 0.5, colmap[3] - 0.5];
    let [k1, k2, p1, p2] = d;
    let undistort = |u: f64, v: f64| {
        let (x0, y0) = ((u - cx) / fx, (v - cy) / fy);
        let (mut x, mut y) = (x0, y0);
        for _ in 0..5 {
            let r2 = x * x + y * y;
            let (tx, ty) = (
                2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
            );
            let icd = 1.0 / (1.0 + k1 * r2 + k2 * r2 * r2);
            x = (x0 - tx) * icd;
            y = (y0 - ty) * icd;
        }
        (fx * x + cx, fy * y + cy)
    };
    let mut pts = Vec::new();
    for k in 1..8 {
        let (s, t) = (k as f64 * (w - 1) as f64 / 8.0, k as f64 * (h - 1) as f64 / 8.0);
        pts.extend([(0.0, t), ((w - 1) as f64, t), (s, 0.0), (s, (h - 1) as f64)]);
    }
    let und: Vec<(f64, f64)> = pts.iter().map(|&(u, v)| undistort(u, v)).collect();
    let min = |f: fn(&(f64, f64)) -> f64| und.iter().map(f).fold(f64::INFINITY, f64::min);
    let max = |f: fn(&(f64, f64)) -> f64| und.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    let (ox0, ox1, oy0, oy1) = (min(|p| p.0), max(|p| p.0), min(|p| p.1), max(|p| p.1));
    let (ncx, ncy) = ((w as f64 - 1.0) * 0.5, (h as f64 - 1.0) * 0.5);
    let s = (ncx / (cx - ox0)).min(ncy / (cy - oy0)).min(ncx / (ox1 - cx)).min(ncy / (oy1 - cy));
    [fx * s, fy * s, ncx, ncy]
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn distorted_iphone_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let s = spec(4, 4);
    write_layout(dir.path(), &s);
    let a = ScannetPp;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    let mut distorted_scenes = 0;
    for (k, sc) in scenes.iter().enumerate() {
        if !iphone_distorted(k) {
            continue;
        }
        distorted_scenes += 1;
        let mode = iphone_depth_mode(k);
        let idir = dir.path().join("data").join(scene_id(k)).join("iphone");
        let synth = scene_for(&s, k).unwrap();
        let r = read_scene(&a, sc);
        assert!(r.skips.is_empty(), "{:?}", r.skips);
        let gt = ground_truth(dir.path(), &sc.name);
        let (iv, ig): (Vec<RawView>, Vec<_>) = r
            .views
            .iter()
            .zip(&gt)
            .filter(|(v, _)| v.frame_id.starts_with("frame_"))
            .map(|(v, g)| (v.clone(), g.clone()))
            .unzip();
        assert_eq!(iv.len(), 4);
        let mut m = Maxima::default();
        compare(&iv, &ig, &mut m);
        let (mut k_rule, mut k_shift) = (0.0f64, f64::INFINITY);
        let (mut exact_rel, mut exact_abs, mut compared) = (Vec::new(), 0.0f64, 0usize);
        for (i, v) in iv.iter().enumerate() {
            let (w, h, colmap, d) = camera_line(&idir, i as u32 + 1);
            assert!(d.iter().any(|x| *x != 0.0), "scene {k} camera {i} is not distorted");
            let want = rule_k(w, h, colmap, d);
            let kk = v.intrinsics;
            for (x, y) in [kk.fx, kk.fy, kk.cx, kk.cy].iter().zip(want) {
                k_rule = k_rule.max((x - y).abs());
            }
            // The undistorted camera differs from the distorted one (alpha = 1 zooms out).
            k_shift = k_shift.min(colmap[0] - kk.fx);
            assert_eq!((kk.cx, kk.cy), ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0));
            // Where the remap landed on valid depth: against the exact depth of the ray.
            let pose = synth.view(2 * i).unwrap().world_from_cam;
            let depth = v.depth.as_ref().unwrap();
            for y in 0..h {
                for x in 0..w {
                    let z = f64::from(depth.get(x, y).unwrap_or(0.0));
                    if z <= 0.0 {
                        continue;
                    }
                    let (a, b) = ((x as f64 - kk.cx) / kk.fx, (y as f64 - kk.cy) / kk.fy);
                    let ray = Ray {
                        origin: Point3::from(pose.translation()),
                        dir: pose.apply_vector(&Vector3::new(a, b, 1.0)),
                    };
                    let t = synth.cast(&ray).unwrap().hit.t;
                    exact_rel.push((z - t).abs() / t);
                    exact_abs = exact_abs.max((z - t).abs());
                    compared += 1;
                }
            }
        }
        // Across frames: DSLR i, iPhone i, DSLR i + 1, ... (views 2i + 1 and 2i of one walk).
        let dslr: Vec<RawView> =
            r.views.iter().filter(|v| v.frame_id.starts_with("DSC")).cloned().collect();
        let mixed: Vec<RawView> =
            dslr.iter().zip(&iv).flat_map(|(d, i)| [d.clone(), i.clone()]).collect();
        let (med, n) = cross_frame(&mixed);
        let rel_med = median(&mut exact_rel);
        let rel_max = exact_rel[exact_rel.len() - 1];
        println!(
            "scannetpp {} iphone {mode:?} distorted: {} frames 320x240, K vs rule max {k_rule:.3e} \
             px (fx zoom-out >= {k_shift:.2} px), max |dK| vs writer {:.3e}, max |dpose| {:.3e}, \
             depth vs writer's remap: max abs {:.3e} m over {} px, valid mismatches {}; vs exact \
             ray depth where valid: median rel {rel_med:.3e}, max rel {rel_max:.3e}, max abs \
             {exact_abs:.3e} m over {compared} px; cross-frame (with the DSLR frames between) \
             median rel {med:.3e} over {n} px",
            sc.name,
            iv.len(),
            m.k_px,
            m.pose,
            m.depth_abs,
            m.depth_pixels,
            m.valid_mismatch
        );
        assert!(k_rule < 1e-6, "K vs rule {k_rule}");
        assert!(k_shift > 1.0, "undistorted focal length must shrink: {k_shift}");
        assert!(m.k_px < 1e-6, "K vs writer {}", m.k_px);
        assert!(m.pose < 1e-9, "pose {}", m.pose);
        let quant = if mode == IphoneDepth::Png { 0.5e-3 + 1e-6 } else { 0.0 };
        assert!(m.depth_abs <= quant, "depth {}", m.depth_abs);
        assert_eq!(m.valid_mismatch, 0, "validity differs from the nearest remap");
        assert!(m.depth_pixels > 4 * 320 * 240 / 2, "{}", m.depth_pixels);
        // Nearest neighbour is off the exact ray by up to half a source pixel (plus the
        // 256x192 sensor grid of depth.bin scenes): small median, edges give the maximum.
        assert!(rel_med < 5e-3, "median rel vs exact {rel_med}");
        assert!(n > 100 && med < 5e-3, "cross-frame {med} over {n}");
    }
    assert_eq!(distorted_scenes, 2);
}

#[test]
fn distorted_iphone_rgb_matches_pinhole_render() {
    let dir = tempfile::tempdir().unwrap();
    let s = spec(2, 2);
    write_layout(dir.path(), &s);
    let synth = scene_for(&s, 1).unwrap();
    let a = ScannetPp;
    let sc = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(1);
    let r = read_scene(&a, &sc);
    let idir = dir.path().join("data").join(scene_id(1)).join("iphone");
    let (mut und_err, mut raw_err, mut n, mut black) = (0.0f64, 0.0f64, 0usize, 0usize);
    for (i, v) in r.views.iter().filter(|v| v.frame_id.starts_with("frame_")).enumerate() {
        assert_eq!(v.rgb.encoding, geloc_ingest::formats::image_size::ImageEncoding::Png);
        let und = image::load_from_memory(&v.rgb.bytes).unwrap().to_rgb8().into_raw();
        let raw = image::open(idir.join(format!("rgb/{}.jpg", v.frame_id))).unwrap().to_rgb8();
        let raw = raw.into_raw();
        let (k, pose) = (v.intrinsics, synth.view(2 * i).unwrap().world_from_cam);
        let (w, h) = (v.width as usize, v.height as usize);
        for y in 0..h {
            for x in 0..w {
                let p = 3 * (y * w + x);
                if und[p..p + 3] == [0, 0, 0] {
                    black += 1;
                    continue;
                }
                let (a, b) = ((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy);
                let ray = Ray {
                    origin: Point3::from(pose.translation()),
                    dir: pose.apply_vector(&Vector3::new(a, b, 1.0)),
                };
                let want = shade(&synth, &ray);
                for c in 0..3 {
                    und_err += (f64::from(und[p + c]) - f64::from(want[c])).abs();
                    raw_err += (f64::from(raw[p + c]) - f64::from(want[c])).abs();
                }
                n += 3;
            }
        }
    }
    let (und_err, raw_err) = (und_err / n as f64, raw_err / n as f64);
    println!(
        "scannetpp iphone undistorted RGB vs exact pinhole render: mean |error| {und_err:.3} \
         (8-bit levels, {n} samples, JPEG q90 + bilinear); distorted image as is: {raw_err:.3}; \
         {black} black (outside the source) pixels"
    );
    assert!(und_err < 6.0, "{und_err}");
    assert!(raw_err > 2.0 * und_err, "undistortion must matter: {raw_err} vs {und_err}");
    assert!(black > 0, "alpha = 1 keeps the whole source, so the corners are empty");
}

/// Replaces the distortion of iPhone camera `id` of scene `k`.
fn set_distortion(root: &Path, k: usize, id: u32, dist: &str) {
    let p = root.join("data").join(scene_id(k)).join("iphone/colmap/cameras.txt");
    let text = std::fs::read_to_string(&p).unwrap();
    let out: String = text
        .lines()
        .map(|l| {
            if l.starts_with(&format!("{id} OPENCV ")) {
                let t: Vec<&str> = l.split_whitespace().collect();
                format!("{} {dist}\n", t[..8].join(" "))
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(&p, out).unwrap();
}

#[test]
fn distorted_iphone_bad_distortion() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), &spec(2, 3));
    let a = ScannetPp;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    // Camera 1 folds over inside the image; camera 2's radial factor turns negative; camera 3
    // stays good.
    set_distortion(dir.path(), 1, 1, "-0.9 0 0 0");
    set_distortion(dir.path(), 1, 2, "-3 0.5 0 0");
    let r = read_scene(&a, &scenes[1]);
    let skips: Vec<_> = r.skips.iter().map(|s| (s.frame_id.clone().unwrap(), s.reason)).collect();
    println!("bad distortion skips: {skips:?}");
    for s in &r.skips {
        println!("  {}: {}", s.reason, s.detail);
        assert!(s.detail.contains("cameras."), "{}", s.detail);
    }
    assert_eq!(
        skips,
        [
            ("frame_000000".to_string(), "invalid_distortion"),
            ("frame_000010".into(), "invalid_distortion")
        ]
    );
    assert_eq!(r.views.iter().filter(|v| v.frame_id.starts_with("frame_")).count(), 1);
    // A NaN coefficient: the COLMAP parser rejects the model, the scene fails naming the file.
    set_distortion(dir.path(), 1, 3, "nan 0 0 0");
    let e = try_read_scene(&a, &scenes[1]).err().unwrap().to_string();
    println!("NaN distortion: {e}");
    assert!(e.contains("cameras.txt"), "{e}");
}
