#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Waymo round trip: geloc-layouts' independent writer (hand-rolled protobuf + TFRecord) ->
//! `waymo` adapter -> views compared with the writer's ground truth; the real sample file;
//! bad input. Run with `--nocapture` to see the measured maxima.

mod common;

use common::Read;
use std::path::{Path, PathBuf};

use geloc_ingest::adapter::{Adapter, RawView, SceneRef};
use geloc_ingest::adapters::waymo::Waymo;
use geloc_ingest::formats::tfrecord::{write_record, TfRecordReader};
use geloc_ingest::formats::waymo_proto::{decode_frame, Frame};
use geloc_ingest::store::rgb::decode_rgb8;
use geloc_ingest::store::RgbEncoding;
use geloc_ingest::{AdapterError, Limits};
use geloc_layouts::layouts::waymo as writer;
use geloc_layouts::{Layout, LayoutSpec};
use nalgebra::{Matrix4, Point3, Vector4};
use prost::Message;
use serde_json::Value;

fn try_read(scene: &SceneRef) -> Result<Read, AdapterError> {
    common::try_read_scene(&Waymo, scene)
}

fn spec() -> LayoutSpec {
    LayoutSpec { scenes: 2, frames: 10, width: Some(160), height: Some(96), seed: 11 }
}

fn write_layout() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let s = writer::Waymo.write(&spec(), dir.path()).unwrap();
    assert_eq!((s.scenes, s.frames), (2, 20));
    dir
}

fn gt_json(out: &Path, scene: &str) -> Value {
    let p = out.join("_geloc_ground_truth").join(format!("{}.json", scene.replace('/', "__")));
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

fn gt_depth(out: &Path, f: &Value) -> Vec<f32> {
    let rel = f["depth_f32"].as_str().unwrap();
    let b = std::fs::read(out.join("_geloc_ground_truth").join(rel)).unwrap();
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Per-pixel lidar depth vs the exact render: relative error to the pixel-centre depth, and
/// whether the value lies within the [min, max] of the 3x3 neighbourhood of exact depths
/// (the lidar point projects within half a pixel of the centre, so on a surface its depth lies
/// between neighbouring centre depths).
#[derive(Default)]
struct DepthStats {
    rel_centre: Vec<f64>,
    outside: usize,
    in_front: usize,
    inside_rel_excess: f64,
    pixels: usize,
}

fn depth_stats(v: &RawView, gt: &[f32], st: &mut DepthStats) {
    let d = v.depth.as_ref().expect("synthetic frames have lidar depth");
    let (w, h) = (d.width(), d.height());
    assert_eq!((w, h), (v.width as usize, v.height as usize));
    for y in 0..h {
        for x in 0..w {
            let z = f64::from(d.data()[y * w + x]);
            if z <= 0.0 {
                continue;
            }
            st.pixels += 1;
            let c = f64::from(gt[y * w + x]);
            if c > 0.0 {
                st.rel_centre.push((z - c).abs() / c);
            }
            let (mut lo, mut hi) = (f64::MAX, 0.0f64);
            for yy in y.saturating_sub(1)..(y + 2).min(h) {
                for xx in x.saturating_sub(1)..(x + 2).min(w) {
                    let g = f64::from(gt[yy * w + xx]);
                    if g > 0.0 {
                        lo = lo.min(g);
                        hi = hi.max(g);
                    }
                }
            }
            let excess = if lo > hi { f64::INFINITY } else { (lo - z).max(z - hi).max(0.0) / z };
            // 1e-5 relative: f32 range (6e-8) and f32 sweep poses (~1e-6 m at 100 m).
            if excess > 1e-5 {
                st.outside += 1;
                if z < lo {
                    st.in_front += 1;
                }
            } else {
                st.inside_rel_excess = st.inside_rel_excess.max(excess);
            }
        }
    }
}

/// Sparse cross-view consistency: each lidar pixel of view a, unprojected with the ingested
/// K and pose and projected into view b, compared with b's depth at the nearest pixel when
/// that pixel has a value within 5% (the same surface).
fn cross_view(a: &RawView, b: &RawView, errs: &mut Vec<f64>) {
    let (Some(da), Some(db)) = (&a.depth, &b.depth) else { return };
    let b_from_a: Matrix4<f64> = b.world_from_cam.inverse().matrix4() * a.world_from_cam.matrix4();
    for y in 0..da.height() {
        for x in 0..da.width() {
            let Some(z) = da.get(x, y).map(f64::from) else { continue };
            let p = a.intrinsics.unproject(x as f64, y as f64, z);
            let q = b_from_a * Vector4::new(p.x, p.y, p.z, 1.0);
            let Some(px) = b.intrinsics.project(&Point3::new(q.x, q.y, q.z)) else { continue };
            let (u, v) = ((px.x + 0.5).floor(), (px.y + 0.5).floor());
            if u < 0.0 || v < 0.0 {
                continue;
            }
            if let Some(zb) = db.get(u as usize, v as usize).map(f64::from) {
                let e = (q.z - zb).abs() / zb;
                if e < 0.05 {
                    errs.push(e);
                }
            }
        }
    }
}

#[test]
fn synthetic_round_trip() {
    let dir = write_layout();
    let out = dir.path();
    let scenes = Waymo.list_scenes(out, &Limits::default()).unwrap();
    let names: Vec<&str> = scenes.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, vec![writer::scene_id(0), writer::scene_id(1)]);
    let (mut k_max, mut pose_max) = (0.0f64, 0.0f64);
    let mut st = DepthStats::default();
    let mut cross = Vec::new();
    let (mut undist_err, mut dist_err) = (Vec::new(), Vec::new());
    for (k, scene) in scenes.iter().enumerate() {
        let r = try_read(scene).unwrap();
        assert!(r.skips.is_empty(), "{:?}", r.skips);
        let segments = geloc_ingest::formats::waymo_proto::read_frames(
            &out.join(format!("{}.tfrecord", scene.name)),
            &Limits::default(),
        )
        .unwrap();
        let gt = gt_json(out, &scene.name);
        let frames = gt["frames"].as_array().unwrap();
        assert_eq!(r.views.len(), frames.len());
        assert!(gt["metric"].as_bool().unwrap());
        for (v, f) in r.views.iter().zip(frames) {
            assert_eq!(v.frame_id, f["frame_id"].as_str().unwrap());
            assert!(v.metric && v.has_depth);
            let gk: Vec<f64> =
                f["k"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let vk = [v.intrinsics.fx, v.intrinsics.fy, v.intrinsics.cx, v.intrinsics.cy];
            for (a, b) in vk.iter().zip(&gk) {
                k_max = k_max.max((a - b).abs());
            }
            let m = v.world_from_cam.matrix4();
            for rr in 0..4 {
                for cc in 0..4 {
                    let g = f["world_from_cam"][rr][cc].as_f64().unwrap();
                    pose_max = pose_max.max((m[(rr, cc)] - g).abs());
                }
            }
            depth_stats(v, &gt_depth(out, f), &mut st);
            if k == 1 {
                // Distorted segment: the delivered image must match the pinhole render much
                // better than the distorted source does.
                let truth = std::fs::read(writer::pinhole_png_path(out, k, &v.frame_id)).unwrap();
                let truth = decode_rgb8(&truth, RgbEncoding::Png, 1 << 24).unwrap();
                let got = decode_rgb8(&v.rgb.bytes, RgbEncoding::Jpeg, 1 << 24).unwrap();
                let (rec, cam) = v.frame_id.split_once('_').unwrap();
                let (rec, cam): (usize, i32) = (rec.parse().unwrap(), cam.parse().unwrap());
                let seg = &segments[rec];
                let src = seg.images.iter().find(|im| im.name == Some(cam)).unwrap();
                let src =
                    decode_rgb8(src.image.as_ref().unwrap(), RgbEncoding::Jpeg, 1 << 24).unwrap();
                let (w, h) = (v.width as usize, v.height as usize);
                let (mut e_u, mut e_d, mut n) = (0.0, 0.0, 0usize);
                for y in h / 8..h - h / 8 {
                    for x in w / 8..w - w / 8 {
                        for c in 0..3 {
                            let i = 3 * (y * w + x) + c;
                            let t = f64::from(truth.data[i]);
                            e_u += (f64::from(got.data[i]) - t).abs();
                            e_d += (f64::from(src.data[i]) - t).abs();
                            n += 1;
                        }
                    }
                }
                undist_err.push(e_u / n as f64);
                dist_err.push(e_d / n as f64);
            }
        }
        // Cross-view: consecutive cameras of a frame, and the same camera one frame apart.
        for a in 0..r.views.len() {
            for b in [a + 1, a + 5] {
                if b < r.views.len() {
                    cross_view(&r.views[a], &r.views[b], &mut cross);
                    cross_view(&r.views[b], &r.views[a], &mut cross);
                }
            }
        }
    }
    let n_rel = st.rel_centre.len();
    let rel_max = st.rel_centre.iter().cloned().fold(0.0, f64::max);
    let rel_med = median(&mut st.rel_centre);
    let cross_n = cross.len();
    let cross_med = median(&mut cross);
    let undist_mean = undist_err.iter().sum::<f64>() / undist_err.len() as f64;
    let dist_mean = dist_err.iter().sum::<f64>() / dist_err.len() as f64;
    println!(
        "waymo round trip: K max |err| = {k_max:.3e} px, pose max |err| = {pose_max:.3e}; \
         lidar pixels = {}, outside 3x3 exact-depth interval = {} ({:.3}%), max excess of the \
         inside ones = {:.3e}, in front of the visible surface = {}; |z - z_centre|/z_centre median = {rel_med:.3e}, max = {rel_max:.3e} \
         (n = {n_rel}); cross-view median rel = {cross_med:.3e} (n = {cross_n}); \
         vs the pinhole render, mean |diff| (of 255): undistorted {undist_mean:.2}, distorted \
         source {dist_mean:.2}",
        st.pixels,
        st.outside,
        100.0 * st.outside as f64 / st.pixels as f64,
        st.inside_rel_excess,
        st.in_front,
    );
    assert!(k_max < 1e-6, "K error {k_max}");
    assert!(pose_max < 1e-9, "pose error {pose_max}");
    assert!(st.pixels > 20 * 200, "too few lidar pixels: {}", st.pixels);
    // Points behind the visible surface are lidar-camera parallax (the roof lidar sees
    // surfaces the cameras do not) that the adapter's lidar-surface visibility test missed:
    // 2.1% of lidar pixels without that test, 0.7% with it (seed 11). Points in front of it
    // are physically impossible for correct geometry except on sub-pixel silhouettes
    // (trunks, sphere rims) the 3x3 centres miss.
    let behind = st.outside - st.in_front;
    assert!((behind as f64) < 0.015 * st.pixels as f64, "{behind} behind");
    assert!((st.in_front as f64) < 0.005 * st.pixels as f64, "{} in front", st.in_front);
    assert!(st.inside_rel_excess < 1e-5);
    assert!(rel_med < 1e-2, "median {rel_med}");
    assert!(cross_n > 1000 && cross_med < 1e-2, "cross-view median {cross_med} (n {cross_n})");
    // Undistorting the wrong way would double the error instead.
    assert!(undist_mean < 0.8 * dist_mean, "undistortion {undist_mean} vs {dist_mean}");
}

fn real_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/waymo")
}

#[test]
fn real_file_gives_five_views_without_depth() {
    let scenes = Waymo.list_scenes(&real_root(), &Limits::default()).unwrap();
    assert_eq!(scenes.len(), 1);
    assert_eq!(scenes[0].name, "pvps_data_one_frame");
    let r = try_read(&scenes[0]).unwrap();
    assert!(r.skips.is_empty(), "{:?}", r.skips);
    assert_eq!(r.views.len(), 5);
    let raw = std::fs::read(real_root().join("pvps_data_one_frame.tfrecord")).unwrap();
    let rec = TfRecordReader::new(raw.as_slice(), Path::new("real"), &Limits::default())
        .next()
        .unwrap()
        .unwrap();
    let frame = decode_frame(&rec).unwrap();
    let ctx = frame.context.as_ref().unwrap();
    let mut centres = Vec::new();
    for (i, v) in r.views.iter().enumerate() {
        assert_eq!(v.frame_id, format!("00000_{}", i + 1));
        assert!(v.depth.is_none() && !v.has_depth);
        let cal = ctx.camera_calibrations.iter().find(|c| c.name == Some(i as i32 + 1)).unwrap();
        assert_eq!((v.width as i32, v.height as i32), (cal.width.unwrap(), cal.height.unwrap()));
        assert_eq!(v.intrinsics.cx, cal.intrinsic[2] - 0.5);
        assert_eq!(v.intrinsics.cy, cal.intrinsic[3] - 0.5);
        // Distorted source -> undistorted, re-encoded JPEG of the same size.
        let src = frame.images.iter().find(|im| im.name == Some(i as i32 + 1)).unwrap();
        assert_ne!(&v.rgb.bytes, src.image.as_ref().unwrap());
        let dec = decode_rgb8(&v.rgb.bytes, RgbEncoding::Jpeg, 1 << 24).unwrap();
        assert_eq!((dec.width, dec.height), (v.width, v.height));
        // The OpenCV optical axis of the FRONT camera points along the vehicle's forward
        // axis (rotated into the world by the image's vehicle pose).
        centres.push(v.world_from_cam.translation());
        if i == 0 {
            let p = src.pose.as_ref().unwrap().matrix().unwrap();
            let fwd = nalgebra::Vector3::new(p[0][0], p[1][0], p[2][0]);
            let z = v.world_from_cam.rotation().column(2).into_owned();
            assert!(z.dot(&fwd) > 0.99, "front camera looks forward: {}", z.dot(&fwd));
        }
    }
    // The five cameras sit on one car roof: centres within 3 m of each other.
    for a in &centres {
        for b in &centres {
            assert!((a - b).norm() < 3.0);
        }
    }
}

/// Decodes every Frame of a segment, lets `edit` change them, and writes a new segment.
fn rewrite(src: &Path, dst: &Path, edit: impl Fn(usize, &mut Frame)) {
    let mut out = Vec::new();
    for (i, rec) in TfRecordReader::open(src, &Limits::default()).unwrap().enumerate() {
        let mut f = decode_frame(&rec.unwrap()).unwrap();
        edit(i, &mut f);
        write_record(&mut out, &f.encode_to_vec()).unwrap();
    }
    std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
    std::fs::write(dst, out).unwrap();
}

fn one_segment_root(bad: &Path) -> SceneRef {
    SceneRef { dataset: "waymo", name: "training/bad".into(), root: bad.to_path_buf() }
}

#[test]
fn bad_input() {
    let dir = write_layout();
    let seg = dir.path().join("training").join(format!("{}.tfrecord", writer::segment_name(0)));
    let bad = tempfile::tempdir().unwrap();
    let bad_file = bad.path().join("training/bad.tfrecord");
    std::fs::create_dir_all(bad_file.parent().unwrap()).unwrap();
    let scene = one_segment_root(bad.path());
    let bytes = std::fs::read(&seg).unwrap();
    let len0 = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;

    // CRC: one flipped payload byte in record 1 -> the scene fails naming file and record.
    let mut b = bytes.clone();
    b[len0 + 16 + 12 + 1000] ^= 0x10;
    std::fs::write(&bad_file, &b).unwrap();
    let msg = try_read(&scene).err().expect("CRC error").to_string();
    println!("CRC flip: {msg}");
    assert!(msg.contains("bad.tfrecord") && msg.contains("record 1") && msg.contains("CRC"));

    // Truncated inside record 1.
    std::fs::write(&bad_file, &bytes[..len0 + 16 + 500]).unwrap();
    let msg = try_read(&scene).err().expect("truncation error").to_string();
    assert!(msg.contains("bad.tfrecord") && msg.contains("truncated"), "{msg}");

    // Garbage payload with valid CRCs: a protobuf decode error naming the record.
    let mut g = Vec::new();
    write_record(&mut g, &[0xff; 40]).unwrap();
    std::fs::write(&bad_file, &g).unwrap();
    let msg = try_read(&scene).err().expect("decode error").to_string();
    assert!(msg.contains("bad.tfrecord") && msg.contains("record 0"), "{msg}");

    // Missing calibration of camera 3, corrupt JPEG of camera 2 in record 0, NaN pose of
    // camera 4 in record 1, non-orthonormal pose of camera 5 in record 1.
    rewrite(&seg, &bad_file, |i, f| {
        if let Some(c) = f.context.as_mut() {
            c.camera_calibrations.retain(|c| c.name != Some(3));
        }
        for im in &mut f.images {
            match (i, im.name.unwrap()) {
                (0, 2) => {
                    let j = im.image.as_mut().unwrap();
                    j.truncate(120);
                }
                (1, 4) => im.pose.as_mut().unwrap().transform[3] = f64::NAN,
                (1, 5) => im.pose.as_mut().unwrap().transform[0] *= 1.5,
                _ => {}
            }
        }
    });
    let r = try_read(&scene).unwrap();
    let mut got: Vec<(String, &str)> =
        r.skips.iter().map(|s| (s.frame_id.clone().unwrap(), s.reason)).collect();
    got.sort();
    for s in &r.skips {
        println!("skip {}: {} ({})", s.frame_id.as_deref().unwrap(), s.reason, s.detail);
        assert_eq!(s.path, bad_file);
    }
    assert_eq!(
        got,
        vec![
            ("00000_2".to_owned(), "bad_image"),
            ("00000_3".to_owned(), "missing_intrinsics"),
            ("00001_3".to_owned(), "missing_intrinsics"),
            ("00001_4".to_owned(), "invalid_pose"),
            ("00001_5".to_owned(), "invalid_pose"),
        ]
    );
    assert_eq!(r.views.len(), 10 - 5);

    // A corrupt range image: that frame's views are skipped, the other frame's are not.
    rewrite(&seg, &bad_file, |i, f| {
        if i == 0 {
            let ri = f.lasers[0].ri_return1.as_mut().unwrap();
            ri.range_image_compressed = Some(b"not zlib".to_vec());
        }
    });
    let r = try_read(&scene).unwrap();
    assert_eq!(r.skips.len(), 5);
    assert!(r.skips.iter().all(|s| s.reason == "bad_range_image"), "{:?}", r.skips);
    assert_eq!(r.views.len(), 5);

    // Without any range image: views without depth, nothing skipped.
    rewrite(&seg, &bad_file, |_, f| {
        for l in &mut f.lasers {
            l.ri_return1 = None;
        }
    });
    let r = try_read(&scene).unwrap();
    assert!(r.skips.is_empty() && r.views.len() == 10);
    assert!(r.views.iter().all(|v| v.depth.is_none() && !v.has_depth));

    // Not a Waymo root; a listed segment that vanished.
    let empty = tempfile::tempdir().unwrap();
    let e = Waymo.list_scenes(empty.path(), &Limits::default()).unwrap_err();
    assert!(matches!(e, AdapterError::Incompatible { .. }), "{e}");
    std::fs::remove_file(&bad_file).unwrap();
    let e = try_read(&scene).err().unwrap();
    assert!(matches!(e, AdapterError::Missing { .. }), "{e}");
}

#[test]
fn registered_with_manifest() {
    let r = geloc_ingest::Registry::builtin();
    let ad = r.get("waymo").unwrap();
    assert!(geloc_layouts::get("waymo").is_some());
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../manifests/waymo.toml");
    let m = geloc_ingest::manifest::DatasetManifest::load(&p).unwrap().manifest;
    assert_eq!(m.name, "waymo");
    assert_eq!((m.metric, m.has_depth), (Some(ad.metric()), Some(ad.has_depth())));
    assert_eq!(m.split_of(&writer::scene_id(0)), "train");
    assert_eq!(m.split_of("validation/segment-1_with_camera_labels"), "val");
    assert_eq!(m.split_of("testing/segment-1_with_camera_labels"), "test");
    assert!(m.selects(&writer::scene_id(1)) && !m.selects("validation/segment-1"));
}
