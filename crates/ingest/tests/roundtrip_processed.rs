#![allow(clippy::unwrap_used, clippy::expect_used)]
//! DUSt3R-preprocessed layouts with their metadata `.npz` files written BY NUMPY (the reference
//! writer; `tests/fixtures/write_npz.py`, `np.savez` as DUSt3R's scripts call it) for CO3Dv2,
//! ScanNet++, ARKitScenes, MegaDepth, Waymo, BlendedMVS, StaticThings3D and WildRGB-D. Scenes are
//! rendered with geloc-synth; the images (JPEG), depth files (16-bit PNG in each dataset's
//! encoding, or f32 EXR) and the npz specs are produced here in the layout's file names; each
//! layout is read through the built-in registry under the dataset's name (so the processed
//! layout is detected). Checks: K equals what numpy stored exactly (after the documented
//! ScanNet++ -0.5 px fix); poses equal the stored matrices (1e-12 for f8, 1e-6 for f4, whose
//! rotations are orthonormal only to f32 rounding); depth equals the stored encoding's exact
//! decode and the rendered depth within the encoding's quantisation; cross-frame consistency.
//! Habitat's processed form is its renderer output, which `roundtrip_habitat.rs` covers.

mod common;

use std::path::Path;

use geloc_ingest::adapter::{RawView, Registry};
use geloc_ingest::formats::exr::encode_exr_depth;
use geloc_ingest::formats::png16::{encode_png16, Gray16};
use geloc_synth::{Frame, Rig, Scene, SceneSpec};
use nalgebra::Matrix4;
use serde_json::{json, Value};

/// How a layout stores the depth.
#[derive(Clone, Copy)]
enum DepthCodec {
    /// uint16 millimetres.
    Mm,
    /// uint16 `d / max * 65535` with the frame's maximum in the npz (CO3D).
    NormMax,
    /// f32 EXR.
    ExrF32,
}

/// One frame as stored, with what the adapter must deliver.
struct Expect {
    scene: String,
    frame_id: String,
    k: [f64; 4],
    pose: Matrix4<f64>,
    pose_tol: f64,
    /// Exact decode of the stored depth.
    depth: Vec<f32>,
    /// The rendered depth and the encoding's quantisation bound.
    rendered: Vec<f32>,
    quant: f64,
}

fn render(rig: Rig, frames: usize, w: usize, h: usize, seed: u64) -> Vec<Frame> {
    Scene::generate(&SceneSpec::new(rig, frames, w, h, seed)).unwrap().render_all().unwrap()
}

fn put(path: &Path, bytes: &[u8]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}

fn jpeg(f: &Frame) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90)
        .encode(&f.rgb, f.width as u32, f.height as u32, image::ExtendedColorType::Rgb8)
        .unwrap();
    out
}

fn round(v: f64, dtype: &str) -> f64 {
    if dtype == "<f4" {
        f64::from(v as f32)
    } else {
        v
    }
}

fn arr(dtype: &str, shape: &[usize], data: &[f64]) -> Value {
    json!({"dtype": dtype, "shape": shape, "data": data})
}

fn k9(k: [f64; 4]) -> [f64; 9] {
    [k[0], 0.0, k[2], 0.0, k[1], k[3], 0.0, 0.0, 1.0]
}

fn c2w16(f: &Frame) -> [f64; 16] {
    let m = f.world_from_cam.matrix4();
    std::array::from_fn(|i| m[(i / 4, i % 4)])
}

/// Writes the depth of `f` at `path` with `codec`; returns (exact decode, quantisation).
fn write_depth(path: &Path, f: &Frame, codec: DepthCodec, max: f64) -> (Vec<f32>, f64) {
    let d = f.depth.data();
    let png = |v: Vec<u16>| {
        let mut b = Vec::new();
        let g = Gray16 { width: f.width as u32, height: f.height as u32, data: v };
        encode_png16(&mut b, &g).unwrap();
        put(path, &b);
    };
    match codec {
        DepthCodec::Mm => {
            let v: Vec<u16> = d.iter().map(|&z| (f64::from(z) * 1000.0).round() as u16).collect();
            let dec = v.iter().map(|&u| (f64::from(u) * 1e-3) as f32).collect();
            png(v);
            (dec, 0.5e-3 + 1e-6)
        }
        DepthCodec::NormMax => {
            let s = max / 65535.0;
            let v: Vec<u16> = d.iter().map(|&z| (f64::from(z) / s).round() as u16).collect();
            let dec = v.iter().map(|&u| (f64::from(u) * s) as f32).collect();
            png(v);
            (dec, 0.5 * s + 1e-6)
        }
        DepthCodec::ExrF32 => {
            put(path, &encode_exr_depth(f.width, f.height, d, false).unwrap());
            (d.to_vec(), 0.0)
        }
    }
}

struct Builder<'a> {
    root: &'a Path,
    spec: Vec<Value>,
    expect: Vec<Expect>,
}

impl Builder<'_> {
    /// Stores frame `f`: image at `img`, depth at `depth`; returns the stored K (rounded to
    /// `dtype`) and the stored camera-to-world (rounded).
    #[allow(clippy::too_many_arguments)]
    fn frame(
        &mut self,
        scene: &str,
        id: &str,
        f: &Frame,
        img: &str,
        depth: &str,
        codec: DepthCodec,
        dtype: &str,
        k_offset: f64,
    ) -> ([f64; 9], [f64; 16], f64) {
        put(&self.root.join(img), &jpeg(f));
        let max = round(f.depth.data().iter().fold(0.0f32, |a, &b| a.max(b)).into(), "<f4");
        let (dec, quant) = write_depth(&self.root.join(depth), f, codec, max);
        let k = f.intrinsics;
        let stored_k = [k.fx, k.fy, k.cx + k_offset, k.cy + k_offset].map(|v| round(v, dtype));
        let c2w = c2w16(f).map(|v| round(v, dtype));
        self.expect.push(Expect {
            scene: scene.to_owned(),
            frame_id: id.to_owned(),
            k: [stored_k[0], stored_k[1], stored_k[2] - k_offset, stored_k[3] - k_offset],
            pose: Matrix4::from_row_slice(&c2w),
            pose_tol: if dtype == "<f4" { 1e-6 } else { 1e-12 },
            depth: dec,
            rendered: f.depth.data().to_vec(),
            quant,
        });
        (k9(stored_k), c2w, max)
    }

    fn npz(&mut self, rel: &str, arrays: Value) {
        let p = self.root.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        self.spec.push(json!({"path": p, "arrays": arrays}));
    }

    /// Runs numpy on the spec (writes the npz files).
    fn write_npz(&self) {
        let spec_path = self.root.join("npz_spec.json");
        std::fs::write(&spec_path, serde_json::to_vec(&self.spec).unwrap()).unwrap();
        let py = common::venv_python();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/write_npz.py");
        let st = std::process::Command::new(py).arg(script).arg(&spec_path).status().unwrap();
        assert!(st.success(), "numpy writer failed");
        std::fs::remove_file(&spec_path).unwrap();
    }

    /// Writes the npz files, ingests `dataset` and checks every expected frame.
    fn check(self, dataset: &str) {
        self.write_npz();
        let ad = Registry::builtin().get(dataset).unwrap();
        let got = common::ingest(ad, self.root);
        let mut views: Vec<&RawView> = Vec::new();
        for (scene, v, skips) in &got {
            assert!(skips.is_empty(), "{dataset} {scene}: {skips:?}");
            views.extend(v);
            let (med, n) = common::cross_frame(v);
            assert!(n > 10 && med < 2e-3, "{dataset} {scene}: cross-frame median {med} ({n})");
        }
        assert_eq!(views.len(), self.expect.len(), "{dataset}: view count");
        let (mut pmax, mut dmax) = (0.0f64, 0.0f64);
        for e in &self.expect {
            let v = views
                .iter()
                .find(|v| v.scene == e.scene && v.frame_id == e.frame_id)
                .unwrap_or_else(|| panic!("{dataset}: no view {}/{}", e.scene, e.frame_id));
            let k = v.intrinsics;
            assert_eq!([k.fx, k.fy, k.cx, k.cy], e.k, "{dataset} {}: K", e.frame_id);
            let dp = (v.world_from_cam.matrix4() - e.pose).abs().max();
            assert!(dp <= e.pose_tol, "{dataset} {}: pose {dp}", e.frame_id);
            let d = v.depth.as_ref().unwrap();
            let mut qmax = 0.0f64;
            assert_eq!(d.data(), &e.depth[..], "{dataset} {}: stored depth", e.frame_id);
            for (a, b) in d.data().iter().zip(&e.rendered) {
                assert_eq!(*a > 0.0, *b > 0.0, "{dataset} {}: validity", e.frame_id);
                qmax = qmax.max(f64::from((a - b).abs()));
            }
            assert!(qmax <= e.quant, "{dataset}: depth {qmax} > {}", e.quant);
            assert_eq!(v.metric, ad.metric());
            pmax = pmax.max(dp);
            dmax = dmax.max(qmax);
        }
        eprintln!(
            "{dataset} (DUSt3R processed, numpy npz): {} views, K exact, max pose err {pmax:.2e}, \
             max depth err vs render {dmax:.2e} (bound {:.2e})",
            views.len(),
            self.expect.iter().map(|e| e.quant).fold(0.0, f64::max)
        );
    }
}

fn builder(root: &Path) -> Builder<'_> {
    Builder { root, spec: Vec::new(), expect: Vec::new() }
}

fn co3d_layout(root: &Path) -> Builder<'_> {
    let mut b = builder(root);
    std::fs::write(root.join("selected_seqs_train.json"), "{}").unwrap();
    for (s, seq) in ["110_13051_23361", "110_13051_23362"].iter().enumerate() {
        let scene = format!("teddybear/{seq}");
        for (i, f) in render(Rig::Orbit, 4, 96, 72, 10 + s as u64).iter().enumerate() {
            let stem = format!("frame{:06}", i + 1);
            let (k, p, max) = b.frame(
                &scene,
                &format!("{:06}", i + 1),
                f,
                &format!("{scene}/images/{stem}.jpg"),
                &format!("{scene}/depths/{stem}.jpg.geometric.png"),
                DepthCodec::NormMax,
                "<f4",
                0.0,
            );
            b.npz(
                &format!("{scene}/images/{stem}.npz"),
                json!({"camera_intrinsics": arr("<f4", &[3, 3], &k),
                       "camera_pose": arr("<f4", &[4, 4], &p),
                       "maximum_depth": arr("<f4", &[], &[max])}),
            );
        }
    }
    b
}

#[test]
fn co3d_processed() {
    let dir = common::tmp();
    co3d_layout(dir.path()).check("co3d");
}

/// Bad input in processed layouts: a truncated npz, a missing key, a missing depth file and a
/// truncated JPEG are frame skips naming the file; a corrupt `scene_metadata.npz` fails the
/// scene naming it; the other frames are delivered.
#[test]
fn processed_bad_input() {
    let dir = common::tmp();
    let b = co3d_layout(dir.path());
    b.write_npz();
    let seq = dir.path().join("teddybear/110_13051_23361");
    let npz1 = seq.join("images/frame000001.npz");
    let bytes = std::fs::read(&npz1).unwrap();
    std::fs::write(&npz1, &bytes[..bytes.len() / 2]).unwrap();
    let npz2 = seq.join("images/frame000002.npz");
    let spec =
        json!([{"path": npz2, "arrays": {"camera_intrinsics": arr("<f4", &[3, 3], &[1.0; 9])}}]);
    let spec_path = dir.path().join("bad_spec.json");
    std::fs::write(&spec_path, serde_json::to_vec(&spec).unwrap()).unwrap();
    let py = common::venv_python();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/write_npz.py");
    assert!(std::process::Command::new(py).arg(script).arg(&spec_path).status().unwrap().success());
    std::fs::remove_file(&spec_path).unwrap();
    std::fs::remove_file(seq.join("depths/frame000003.jpg.geometric.png")).unwrap();
    let jpg4 = seq.join("images/frame000004.jpg");
    let bytes = std::fs::read(&jpg4).unwrap();
    std::fs::write(&jpg4, &bytes[..bytes.len() - 100]).unwrap();
    let ad = Registry::builtin().get("co3d").unwrap();
    let (views, skips) = common::ingest_scene(ad, dir.path(), "teddybear/110_13051_23361").unwrap();
    let got: Vec<(&str, &str)> =
        skips.iter().map(|k| (k.frame_id.as_deref().unwrap(), k.reason)).collect();
    assert_eq!(
        got,
        vec![
            ("000001", "bad_camera"),
            ("000002", "bad_camera"),
            ("000003", "missing_depth"),
            ("000004", "bad_image")
        ]
    );
    assert!(skips[0].detail.contains("frame000001.npz"), "{}", skips[0].detail);
    assert!(skips[1].detail.contains("camera_pose"), "{}", skips[1].detail);
    assert!(skips[2].path.ends_with("frame000003.jpg.geometric.png"));
    assert!(skips[3].detail.contains("truncated"), "{}", skips[3].detail);
    assert!(views.is_empty());
    let (other, none) = common::ingest_scene(ad, dir.path(), "teddybear/110_13051_23362").unwrap();
    assert_eq!((other.len(), none.len()), (4, 0));

    // ScanNet++: a corrupt scene_metadata.npz fails that scene, naming the file.
    let sdir = common::tmp();
    let scene = sdir.path().join("0a5c013435");
    for sub in ["images", "depth"] {
        std::fs::create_dir_all(scene.join(sub)).unwrap();
    }
    std::fs::write(scene.join("scene_metadata.npz"), b"PK\x03\x04 not a zip").unwrap();
    let ad = Registry::builtin().get("scannetpp").unwrap();
    let e = common::ingest_scene(ad, sdir.path(), "0a5c013435").unwrap_err();
    assert!(e.to_string().contains("scene_metadata.npz"), "{e}");
}

/// `scene_metadata.npz` of ScanNet++ / ARKitScenes from per-frame (name, K row, c2w).
fn scene_metadata(rows: &[(String, Vec<f64>, [f64; 16])], kshape: &[usize], dt: &str) -> Value {
    let n = rows.len();
    let names: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    let k: Vec<f64> = rows.iter().flat_map(|r| r.1.clone()).collect();
    let t: Vec<f64> = rows.iter().flat_map(|r| r.2).collect();
    let mut ks = vec![n];
    ks.extend(kshape);
    json!({"images": {"dtype": "str", "shape": [n], "data": names},
           "intrinsics": arr(dt, &ks, &k),
           "trajectories": arr(dt, &[n, 4, 4], &t),
           "pairs": arr("<i8", &[1, 2], &[0.0, 1.0])})
}

#[test]
fn scannetpp_processed() {
    let dir = common::tmp();
    let mut b = builder(dir.path());
    for (s, scene) in ["0a5c013435", "1b9f8c1e2d"].iter().enumerate() {
        let mut rows = Vec::new();
        for (i, f) in render(Rig::Indoor, 4, 96, 72, 20 + s as u64).iter().enumerate() {
            let base =
                if i % 2 == 0 { format!("DSC{:05}", 100 + i) } else { format!("frame_{i:06}") };
            // DUSt3R stores COLMAP (pixel-edge) intrinsics: +0.5 px, undone by the reader.
            let (k, p, _) = b.frame(
                scene,
                &base,
                f,
                &format!("{scene}/images/{base}.jpg"),
                &format!("{scene}/depth/{base}.png"),
                DepthCodec::Mm,
                "<f4",
                0.5,
            );
            rows.push((base, k.to_vec(), p));
        }
        b.npz(&format!("{scene}/scene_metadata.npz"), scene_metadata(&rows, &[3, 3], "<f4"));
    }
    b.check("scannetpp");
}

#[test]
fn arkitscenes_processed() {
    let dir = common::tmp();
    let mut b = builder(dir.path());
    for (s, split) in ["Training", "Test"].iter().enumerate() {
        let vid = 41_069_021 + s;
        let scene = format!("{split}/{vid}");
        let mut rows = Vec::new();
        // Portrait for the second scene (a rotated video).
        let (w, h) = if s == 0 { (96, 72) } else { (72, 96) };
        for (i, f) in render(Rig::Indoor, 4, w, h, 30 + s as u64).iter().enumerate() {
            let name = format!("{vid}_{:.3}", 100.0 + 0.05 * i as f64);
            let (k, p, _) = b.frame(
                &scene,
                name.split_once('_').unwrap().1,
                f,
                &format!("{scene}/vga_wide/{name}.jpg"),
                &format!("{scene}/lowres_depth/{name}.png"),
                DepthCodec::Mm,
                "<f8",
                0.0,
            );
            let row = vec![w as f64, h as f64, k[0], k[4], k[2], k[5]];
            rows.push((format!("{name}.png"), row, p));
        }
        b.npz(&format!("{scene}/scene_metadata.npz"), scene_metadata(&rows, &[6], "<f8"));
    }
    b.check("arkitscenes");
}

#[test]
fn megadepth_processed() {
    let dir = common::tmp();
    let mut b = builder(dir.path());
    for (s, scene) in ["0001/0", "0015/1"].iter().enumerate() {
        for (i, f) in render(Rig::Scattered, 4, 96, 72, 40 + s as u64).iter().enumerate() {
            let name = format!("{}_{i}ab12_o", 1000 + i);
            let (k, p, _) = b.frame(
                scene,
                &name,
                f,
                &format!("{scene}/{name}.jpg.jpg"),
                &format!("{scene}/{name}.jpg.exr"),
                DepthCodec::ExrF32,
                "<f8",
                0.0,
            );
            b.npz(
                &format!("{scene}/{name}.jpg.npz"),
                json!({"intrinsics": arr("<f8", &[3, 3], &k), "cam2world": arr("<f8", &[4, 4], &p)}),
            );
        }
    }
    b.check("megadepth");
}

#[test]
fn waymo_processed() {
    let dir = common::tmp();
    let mut b = builder(dir.path());
    let scene = "segment-10017090168044687777_6380_000_6400_000_with_camera_labels.tfrecord";
    for (i, f) in render(Rig::Drive, 4, 128, 64, 50).iter().enumerate() {
        let id = format!("{:05}_{}", i / 2, 1 + i % 2);
        let (k, p, _) = b.frame(
            scene,
            &id,
            f,
            &format!("{scene}/{id}.jpg"),
            &format!("{scene}/{id}.exr"),
            DepthCodec::ExrF32,
            "<f4",
            0.0,
        );
        b.npz(
            &format!("{scene}/{id}.npz"),
            json!({"intrinsics": arr("<f4", &[3, 3], &k), "cam2world": arr("<f4", &[4, 4], &p),
                   "distortion": arr("<f4", &[5], &[0.0; 5])}),
        );
    }
    if Registry::builtin().get("waymo").is_some() {
        b.check("waymo");
    }
}

#[test]
fn blendedmvs_processed() {
    let dir = common::tmp();
    let mut b = builder(dir.path());
    let scene = "5a0b00000000000000000014";
    for (i, f) in render(Rig::Scattered, 4, 96, 72, 60).iter().enumerate() {
        let id = format!("{i:08}");
        let (k, p, _) = b.frame(
            scene,
            &id,
            f,
            &format!("{scene}/{id}.jpg"),
            &format!("{scene}/{id}.exr"),
            DepthCodec::ExrF32,
            "<f8",
            0.0,
        );
        let r: Vec<f64> = (0..9).map(|j| p[(j / 3) * 4 + j % 3]).collect();
        b.npz(
            &format!("{scene}/{id}.npz"),
            json!({"intrinsics": arr("<f8", &[3, 3], &k),
                   "R_cam2world": arr("<f8", &[3, 3], &r),
                   "t_cam2world": arr("<f8", &[3], &[p[3], p[7], p[11]])}),
        );
    }
    b.check("blendedmvs");
}

#[test]
fn staticthings3d_processed() {
    let dir = common::tmp();
    let mut b = builder(dir.path());
    let scene = "TRAIN/A/0000";
    for (i, f) in render(Rig::Stereo, 4, 96, 54, 70).iter().enumerate() {
        let (n, cam) = (format!("{:04}", 6 + i / 2), ["left", "right"][i % 2]);
        let (k, p, _) = b.frame(
            scene,
            &format!("{n}_{cam}"),
            f,
            &format!("{scene}/{cam}/{n}_clean.jpg"),
            &format!("{scene}/{cam}/{n}.exr"),
            DepthCodec::ExrF32,
            "<f4",
            0.0,
        );
        put(&dir.path().join(format!("{scene}/{cam}/{n}_final.jpg")), &jpeg(f));
        b.npz(
            &format!("{scene}/{cam}/{n}.npz"),
            json!({"intrinsics": arr("<f4", &[3, 3], &k), "cam2world": arr("<f4", &[4, 4], &p)}),
        );
    }
    b.check("staticthings3d");
}

#[test]
fn wildrgbd_processed() {
    let dir = common::tmp();
    let mut b = builder(dir.path());
    let scene = "apple/scene_001";
    for (i, f) in render(Rig::Orbit, 4, 96, 72, 80).iter().enumerate() {
        let id = format!("{i:05}");
        let (k, p, _) = b.frame(
            scene,
            &id,
            f,
            &format!("{scene}/rgb/{id}.jpg"),
            &format!("{scene}/depth/{id}.png"),
            DepthCodec::Mm,
            "<f4",
            0.0,
        );
        b.npz(
            &format!("{scene}/metadata/{id}.npz"),
            json!({"camera_intrinsics": arr("<f4", &[3, 3], &k),
                   "camera_pose": arr("<f4", &[4, 4], &p)}),
        );
    }
    b.check("wildrgbd");
}
