#![allow(clippy::unwrap_used, clippy::expect_used)]
//! ScanNet++ round trip: `geloc_layouts` writer -> scannetpp adapter -> views equal to the
//! ground truth, for the three iPhone depth storages (extracted mm PNG; `depth.bin` whole-file
//! deflate f32; `depth.bin` per-frame LZ4 mm / deflate f32, at 256x192 under 320x240 RGB) and
//! the DSLR stream (fisheye undistorted to a pinhole camera, depth rendered from the scan
//! mesh PLY): K within 1e-6 px after the -0.5 px COLMAP conversion, poses 1e-9, depth within
//! the storage's quantisation (mesh depth: median relative error vs the analytic depth),
//! masks applied, cross-frame consistency, the undistorted image against an exact pinhole
//! render of the same scene, and bad input. Scene 1 (odd) has a distorted iPhone `OPENCV`
//! camera: its ground truth is the undistorted camera (roundtrip_scannetpp_distorted.rs
//! checks it against an independent implementation of the rule).

mod common;

use std::path::Path;

use common::{compare, cross_frame, ground_truth, read_scene, try_read_scene, GtFrame, Maxima};
use geloc_ingest::adapter::{Adapter, RawView};
use geloc_ingest::adapters::scannetpp::ScannetPp;
use geloc_ingest::Limits;
use geloc_layouts::layouts::scannetpp::{iphone_depth_mode, scene_for, scene_id, IphoneDepth};
use geloc_layouts::layouts::scannetpp_dslr::{dslr_camera, dslr_size, shade};
use geloc_layouts::LayoutSpec;
use geloc_synth::primitives::Ray;
use nalgebra::{Point3, Vector3};

fn spec(scenes: usize, frames: usize) -> LayoutSpec {
    LayoutSpec { scenes, frames, width: Some(320), height: Some(240), seed: 11 }
}

fn write_layout(dir: &Path, s: &LayoutSpec) {
    geloc_layouts::get("scannetpp").unwrap().write(s, dir).unwrap();
}

fn is_dslr(id: &str) -> bool {
    id.starts_with("DSC")
}

/// Median of a slice (sorted copy).
fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Mesh-rendered depth vs analytic ground truth: (median rel error, fraction of pixels whose
/// validity differs, pixels compared).
fn mesh_depth_errors(views: &[&RawView], gt: &[&GtFrame]) -> (f64, f64, usize) {
    let (mut rel, mut mismatch, mut total) = (Vec::new(), 0usize, 0usize);
    for (v, g) in views.iter().zip(gt) {
        let d = v.depth.as_ref().unwrap().data();
        for (a, b) in d.iter().zip(g.depth.as_ref().unwrap()) {
            total += 1;
            match (*a > 0.0, *b > 0.0) {
                (true, true) => rel.push(f64::from((a - b).abs() / b)),
                (false, false) => {}
                _ => mismatch += 1,
            }
        }
    }
    let mean = rel.iter().sum::<f64>() / rel.len() as f64;
    let mut sorted = rel.clone();
    sorted.sort_by(f64::total_cmp);
    let p99 = sorted[sorted.len() * 99 / 100];
    println!(
        "  mesh depth vs analytic: mean rel {mean:.3e}, p99 rel {p99:.3e}, max rel {:.3e}",
        sorted[sorted.len() - 1]
    );
    (median(&rel), mismatch as f64 / total as f64, rel.len())
}

#[test]
fn scannetpp_round_trip_iphone_and_dslr() {
    let dir = tempfile::tempdir().unwrap();
    let s = spec(3, 4);
    write_layout(dir.path(), &s);
    let a = ScannetPp;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    assert_eq!(scenes.len(), 3);
    for (k, sc) in scenes.iter().enumerate() {
        let mode = iphone_depth_mode(k);
        let r = read_scene(&a, sc);
        assert!(r.skips.is_empty(), "{:?}", r.skips);
        let gt = ground_truth(dir.path(), &sc.name);
        assert_eq!(r.views.len(), gt.len());
        assert_eq!(r.views.iter().filter(|v| is_dslr(&v.frame_id)).count(), 4);
        // iPhone frames: exact K / pose, depth within the storage's quantisation.
        let (iv, ig): (Vec<RawView>, Vec<GtFrame>) = r
            .views
            .iter()
            .zip(&gt)
            .filter(|(v, _)| !is_dslr(&v.frame_id))
            .map(|(v, g)| (v.clone(), g.clone()))
            .unzip();
        let mut m = Maxima::default();
        let mut exact_f32_frames = 0;
        for (i, (v, g)) in iv.iter().zip(&ig).enumerate() {
            let mut fm = Maxima::default();
            compare(std::slice::from_ref(v), std::slice::from_ref(g), &mut fm);
            // Whole-file frames and odd per-frame frames are float32: exact.
            let f32_frame =
                mode == IphoneDepth::BinWhole || (mode == IphoneDepth::BinPerFrame && i % 2 == 1);
            if f32_frame {
                assert_eq!(fm.depth_abs, 0.0, "{}: f32 depth must be exact", v.frame_id);
                exact_f32_frames += 1;
            }
            m.k_px = m.k_px.max(fm.k_px);
            m.pose = m.pose.max(fm.pose);
            m.depth_abs = m.depth_abs.max(fm.depth_abs);
            m.valid_mismatch += fm.valid_mismatch;
            m.depth_pixels += fm.depth_pixels;
        }
        let (med, n) = cross_frame(&iv);
        println!(
            "scannetpp {} iphone {mode:?}: {} frames at {}x{} ({exact_f32_frames} exact f32), \
             max |dK| = {:.3e} px, max |dpose| = {:.3e}, depth max abs = {:.3e} m over {} px, \
             valid mismatches {}, cross-frame median rel = {med:.3e} over {n} px",
            sc.name,
            iv.len(),
            iv[0].width,
            iv[0].height,
            m.k_px,
            m.pose,
            m.depth_abs,
            m.depth_pixels,
            m.valid_mismatch
        );
        assert!(m.k_px < 1e-6, "K {}", m.k_px);
        assert!(m.pose < 1e-9, "pose {}", m.pose);
        assert!(m.depth_abs <= 0.5e-3 + 1e-6, "depth {}", m.depth_abs);
        assert_eq!(m.valid_mismatch, 0, "anonymisation mask not applied");
        assert!(m.depth_pixels > 1000);
        assert!(n > 100, "cross-frame samples {n}");
        // Nearest-upsampled 256x192 depth under 320x240 RGB is off by up to 0.4 px in position.
        let bound = if mode == IphoneDepth::Png { 1e-3 } else { 5e-3 };
        assert!(med < bound, "cross-frame median {med}");
        if mode == IphoneDepth::Png {
            // The +0.5 px fix: cx is the COLMAP value minus 0.5 (DUSt3R keeps the COLMAP value).
            assert!((iv[0].intrinsics.cx - 159.5).abs() < 1e-9, "cx {}", iv[0].intrinsics.cx);
        } else {
            assert_eq!((iv[0].width, iv[0].height), (320, 240));
            assert_eq!(iv[0].depth.as_ref().unwrap().width(), 320);
        }
        // DSLR frames: K and pose exact, mesh depth vs analytic depth.
        let (dv, dg): (Vec<&RawView>, Vec<&GtFrame>) =
            r.views.iter().zip(&gt).filter(|(v, _)| is_dslr(&v.frame_id)).unzip();
        let mut dm = Maxima::default();
        for (v, g) in dv.iter().zip(&dg) {
            assert_eq!(v.frame_id, g.frame_id);
            let kk = v.intrinsics;
            for (x, y) in [kk.fx, kk.fy, kk.cx, kk.cy].iter().zip(g.k) {
                dm.k_px = dm.k_px.max((x - y).abs());
            }
            dm.pose = dm.pose.max((v.world_from_cam.matrix4() - g.world_from_cam).abs().max());
            // +0.5 px fix: the delivered principal point is the pixel-centre image centre.
            let (cw, ch) = (f64::from(v.width) - 1.0, f64::from(v.height) - 1.0);
            assert_eq!((kk.cx, kk.cy), (cw / 2.0, ch / 2.0));
        }
        let (mrel, mis, px) = mesh_depth_errors(&dv, &dg);
        let owned: Vec<RawView> = dv.iter().map(|v| (*v).clone()).collect();
        let (dmed, dn) = cross_frame(&owned);
        println!(
            "scannetpp {} dslr: {} frames {}x{}, K fx {:.6} fy {:.6}, max |dK| = {:.3e} px, \
             max |dpose| = {:.3e}, mesh depth vs analytic: median rel = {mrel:.3e} over {px} px, \
             validity mismatch {:.3}%, cross-frame median rel = {dmed:.3e} over {dn} px",
            sc.name,
            dv.len(),
            dv[0].width,
            dv[0].height,
            dv[0].intrinsics.fx,
            dv[0].intrinsics.fy,
            dm.k_px,
            dm.pose,
            100.0 * mis
        );
        assert!(dm.k_px < 1e-6, "DSLR K {}", dm.k_px);
        assert!(dm.pose < 1e-9, "DSLR pose {}", dm.pose);
        assert!(mrel < 1e-4, "mesh depth median rel {mrel}");
        assert!(mis < 0.02, "validity mismatch {mis}");
        assert!(px > 4 * 320 * 213 / 2, "{px}");
        assert!(dn > 100 && dmed < 1e-3, "DSLR cross-frame {dmed} over {dn}");
        // Across devices: DSLR i, iPhone i, DSLR i + 1, ... (views 2i + 1 and 2i of one walk).
        let mixed: Vec<RawView> =
            owned.iter().zip(&iv).flat_map(|(d, i)| [d.clone(), i.clone()]).collect();
        let (xmed, xn) = cross_frame(&mixed);
        println!(
            "scannetpp {} dslr <-> iphone cross-frame median rel = {xmed:.3e} over {xn} px",
            sc.name
        );
        assert!(xn > 100 && xmed < bound, "cross-device {xmed} over {xn}");
    }
}

/// Decodes a view's RGB.
fn rgb_of(v: &RawView) -> Vec<u8> {
    image::load_from_memory(&v.rgb.bytes).unwrap().to_rgb8().into_raw()
}

#[test]
fn scannetpp_dslr_undistorted_image_matches_pinhole_render() {
    let dir = tempfile::tempdir().unwrap();
    let s = spec(1, 3);
    write_layout(dir.path(), &s);
    let scene = scene_for(&s, 0).unwrap();
    let a = ScannetPp;
    let sc = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(0);
    let r = read_scene(&a, &sc);
    let (w, h) = dslr_size(320);
    let ddir = dir.path().join("data").join(scene_id(0)).join("dslr");
    let (mut und_err, mut raw_err, mut shifted_err, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for (i, v) in r.views.iter().filter(|v| is_dslr(&v.frame_id)).enumerate() {
        assert_eq!(v.rgb.encoding, geloc_ingest::formats::image_size::ImageEncoding::Png);
        let und = rgb_of(v);
        let raw = image::open(ddir.join(format!("resized_images/{}.JPG", v.frame_id)))
            .unwrap()
            .to_rgb8()
            .into_raw();
        let k = v.intrinsics;
        let pose = scene.view(2 * i + 1).unwrap().world_from_cam;
        let (cam, dist) = dslr_camera(w, h);
        for y in 2..h - 2 {
            for x in 2..w - 2 {
                // Only pixels whose fisheye source is inside the image.
                let (a, b) = ((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy);
                let (sx, sy) =
                    geloc_layouts::layouts::scannetpp_dslr::fisheye_pixel(&cam, &dist, a, b);
                if !(sx >= 1.0 && sy >= 1.0 && sx <= (w - 2) as f64 && sy <= (h - 2) as f64) {
                    continue;
                }
                let ray = Ray {
                    origin: Point3::from(pose.translation()),
                    dir: pose.apply_vector(&Vector3::new(a, b, 1.0)),
                };
                let want = shade(&scene, &ray);
                // The upstream bug: K taken +0.5 px off (COLMAP convention read as OpenCV).
                let (a2, b2) = ((x as f64 - k.cx - 0.5) / k.fx, (y as f64 - k.cy - 0.5) / k.fy);
                let ray2 = Ray {
                    origin: Point3::from(pose.translation()),
                    dir: pose.apply_vector(&Vector3::new(a2, b2, 1.0)),
                };
                let bug = shade(&scene, &ray2);
                let p = 3 * (y * w + x);
                for c in 0..3 {
                    und_err += (f64::from(und[p + c]) - f64::from(want[c])).abs();
                    raw_err += (f64::from(raw[p + c]) - f64::from(want[c])).abs();
                    shifted_err += (f64::from(und[p + c]) - f64::from(bug[c])).abs();
                }
                n += 3;
            }
        }
    }
    let (und_err, raw_err, shifted_err) =
        (und_err / n as f64, raw_err / n as f64, shifted_err / n as f64);
    println!(
        "scannetpp dslr undistorted vs exact pinhole render: mean |error| = {und_err:.3} \
         (8-bit levels, {n} samples; JPEG q95 + bilinear); distorted image as is: {raw_err:.3}; \
         vs a render with K +0.5 px (the upstream bug): {shifted_err:.3}"
    );
    assert!(shifted_err > und_err * 1.1, "K must be the pixel-centre one: {shifted_err}");
    assert!(und_err < 6.0, "{und_err}");
    assert!(raw_err > 3.0 * und_err, "undistortion must matter: {raw_err} vs {und_err}");
}

#[test]
fn scannetpp_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), &spec(2, 5));
    let a = ScannetPp;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    let scene = scenes[0].clone();
    let sdir = dir.path().join("data").join(scene_id(0));
    let idir = sdir.join("iphone");
    // iPhone 0: missing image; 1: truncated depth; 2: corrupt JPEG; 3: a distortion that folds
    // over inside the image (not invertible).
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
                l.trim_end().replace(" 0 0 0 0", " -0.9 0 0 0")
            } else {
                l.into()
            }
        })
        .collect();
    std::fs::write(idir.join("colmap/cameras.txt"), fixed.join("\n") + "\n").unwrap();
    // DSLR: DSC00100 mask missing, DSC00101 corrupt JPEG.
    let ddir = sdir.join("dslr");
    std::fs::remove_file(ddir.join("resized_anon_masks/DSC00100.png")).unwrap();
    std::fs::write(ddir.join("resized_images/DSC00101.JPG"), b"\xff\xd8\xff\xe0garbage").unwrap();
    let r = read_scene(&a, &scene);
    let reasons: Vec<_> = r.skips.iter().map(|s| (s.frame_id.clone().unwrap(), s.reason)).collect();
    println!("scannetpp bad input skips: {reasons:?}");
    let want = [
        ("DSC00100", "missing_mask"),
        ("DSC00101", "bad_image"),
        ("frame_000000", "missing_image"),
        ("frame_000010", "bad_depth"),
        ("frame_000020", "bad_image"),
        ("frame_000030", "invalid_distortion"),
    ];
    assert_eq!(reasons, want.map(|(a, b)| (a.to_string(), b)));
    assert!(r.skips[3].detail.contains("frame_000010.png"));
    assert!(r.skips[5].detail.contains("cameras."), "{}", r.skips[5].detail);
    assert!(r.skips[5].detail.contains("not invertible"), "{}", r.skips[5].detail);
    assert_eq!(r.views.len(), 3 + 1);
    // Mesh missing, then truncated: every DSLR frame is skipped, the iPhone frames remain.
    let mesh = sdir.join("scans/mesh_aligned_0.05.ply");
    let mb = std::fs::read(&mesh).unwrap();
    std::fs::remove_file(&mesh).unwrap();
    let r = read_scene(&a, &scene);
    assert_eq!(r.skips.iter().filter(|s| s.reason == "missing_mesh").count(), 3);
    std::fs::write(&mesh, &mb[..mb.len() - 10]).unwrap();
    let r = read_scene(&a, &scene);
    let bad: Vec<_> = r.skips.iter().filter(|s| s.reason == "bad_mesh").collect();
    assert_eq!(bad.len(), 3);
    assert!(bad[0].detail.contains("mesh_aligned_0.05.ply"), "{}", bad[0].detail);
    assert_eq!(r.views.iter().filter(|v| !is_dslr(&v.frame_id)).count(), 1);
    // An unsupported DSLR camera model.
    std::fs::write(&mesh, &mb).unwrap();
    let cpath = ddir.join("colmap/cameras.txt");
    let c = std::fs::read_to_string(&cpath).unwrap();
    let c2: String = c
        .lines()
        .map(|l| {
            if l.starts_with("1 OPENCV_FISHEYE") {
                let p: Vec<&str> = l.split(' ').collect();
                format!("1 SIMPLE_RADIAL {} {} {} {} {} 0.01\n", p[2], p[3], p[4], p[6], p[7])
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(&cpath, c2).unwrap();
    let r = read_scene(&a, &scene);
    assert_eq!(r.skips.iter().filter(|s| s.reason == "unsupported_camera").count(), 3);
    // depth.bin of the wrong size (scene 1 stores whole-file deflate): its frames are skipped
    // naming depth.bin.
    let bin = dir.path().join("data").join(scene_id(1)).join("iphone/depth.bin");
    let bb = std::fs::read(&bin).unwrap();
    let mut z = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut z, &vec![0u8; 1000]).unwrap();
    std::fs::write(&bin, z.finish().unwrap()).unwrap();
    let r = read_scene(&a, &scenes[1]);
    let bad: Vec<_> = r.skips.iter().filter(|s| s.reason == "bad_depth").collect();
    assert_eq!(bad.len(), 5, "{:?}", r.skips);
    assert!(bad[0].detail.contains("depth.bin") && bad[0].detail.contains("multiple"));
    std::fs::write(&bin, &bb[..bb.len() / 2]).unwrap();
    let r = read_scene(&a, &scenes[1]);
    assert_eq!(r.skips.iter().filter(|s| s.reason == "bad_depth").count(), 5);
    // A corrupt model: the scene fails naming the file.
    std::fs::write(idir.join("colmap/images.txt"), "1 0.5 x 0 0 0 0 0 1 a.jpg\n\n").unwrap();
    let e = try_read_scene(&a, &scene).err().unwrap().to_string();
    assert!(e.contains("images.txt"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    assert!(a.list_scenes(empty.path(), &Limits::default()).is_err());
}
