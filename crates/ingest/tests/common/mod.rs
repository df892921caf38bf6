//! Shared round-trip machinery of the adapter tests: run an adapter on a directory a
//! `geloc_layouts` writer produced, read the writer's ground truth
//! (`_geloc_ground_truth/<scene>.json`, see geloc-layouts `layouts::common`), compare the
//! views with it, and check cross-frame depth consistency.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use geloc_ingest::adapter::{Adapter, RawView, SceneItem, SceneRef, Sink, Skip};
use geloc_ingest::{AdapterError, Limits};
use nalgebra::{Matrix4, Point3};

/// Everything an adapter delivered for one scene.
pub struct Read {
    pub views: Vec<RawView>,
    pub skips: Vec<Skip>,
}

/// Reads one scene fully, returning the error if the scene fails.
pub fn try_read_scene(adapter: &dyn Adapter, scene: &SceneRef) -> Result<Read, AdapterError> {
    let (mut views, mut skips) = (Vec::new(), Vec::new());
    adapter.read_scene(
        scene,
        &Limits::default(),
        &mut Sink::new(&mut |item| {
            match item {
                SceneItem::View(v) => views.push(*v),
                SceneItem::Skipped(s) => skips.push(s),
            }
            ControlFlow::Continue(())
        }),
    )?;
    Ok(Read { views, skips })
}

/// Reads one scene fully; panics if the scene fails.
pub fn read_scene(adapter: &dyn Adapter, scene: &SceneRef) -> Read {
    try_read_scene(adapter, scene).unwrap_or_else(|e| panic!("scene {}: {e}", scene.name))
}

/// Views and skips of every scene under `root`, by scene name.
pub fn ingest(ad: &dyn Adapter, root: &Path) -> Vec<(String, Vec<RawView>, Vec<Skip>)> {
    ad.list_scenes(root, &Limits::default())
        .unwrap()
        .into_iter()
        .map(|s| {
            let r = read_scene(ad, &s);
            (s.name, r.views, r.skips)
        })
        .collect()
}

/// Views and skips of one scene (errors returned).
pub fn ingest_scene(
    ad: &dyn Adapter,
    root: &Path,
    scene: &str,
) -> Result<(Vec<RawView>, Vec<Skip>), AdapterError> {
    let s = ad
        .list_scenes(root, &Limits::default())?
        .into_iter()
        .find(|s| s.name == scene)
        .unwrap_or_else(|| panic!("no scene {scene}"));
    let r = try_read_scene(ad, &s)?;
    Ok((r.views, r.skips))
}

/// One ground-truth frame.
#[derive(Debug, Clone)]
pub struct GtFrame {
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    /// `[fx, fy, cx, cy]`, pixel-centre convention.
    pub k: [f64; 4],
    pub world_from_cam: Matrix4<f64>,
    pub metric: bool,
    /// Exact depth, when the adapter must deliver depth.
    pub depth: Option<Vec<f32>>,
}

/// Reads the ground truth of `scene` written under `root`.
pub fn ground_truth(root: &Path, scene: &str) -> Vec<GtFrame> {
    let dir = root.join("_geloc_ground_truth");
    let p = dir.join(format!("{}.json", scene.replace('/', "__")));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&p).unwrap_or_else(|e| panic!("{p:?}: {e}")))
            .unwrap();
    assert_eq!(v["scene"].as_str().unwrap(), scene);
    let metric = v["metric"].as_bool().unwrap();
    v["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let k: Vec<f64> =
                f["k"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let mut m = Matrix4::zeros();
            for (r, row) in f["world_from_cam"].as_array().unwrap().iter().enumerate() {
                for (c, x) in row.as_array().unwrap().iter().enumerate() {
                    m[(r, c)] = x.as_f64().unwrap();
                }
            }
            let depth = f["depth_f32"].as_str().map(|rel| {
                std::fs::read(dir.join(rel))
                    .unwrap()
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect()
            });
            GtFrame {
                frame_id: f["frame_id"].as_str().unwrap().to_owned(),
                width: f["width"].as_u64().unwrap() as u32,
                height: f["height"].as_u64().unwrap() as u32,
                k: [k[0], k[1], k[2], k[3]],
                world_from_cam: m,
                metric,
                depth,
            }
        })
        .collect()
}

/// Worst deviations over all compared frames.
#[derive(Debug, Default, Clone, Copy)]
pub struct Maxima {
    /// Frames compared.
    pub frames: usize,
    /// Largest |K entry difference| in pixels.
    pub k_px: f64,
    /// Largest |pose matrix entry difference|.
    pub pose: f64,
    /// Largest absolute depth error over pixels valid in both.
    pub depth_abs: f64,
    /// Largest relative depth error over pixels valid in both.
    pub depth_rel: f64,
    /// Pixels valid in one depth but not in the other.
    pub valid_mismatch: usize,
    /// Pixels valid in both.
    pub depth_pixels: usize,
    /// Worst cross-frame median seen (set by the caller).
    pub cross_median_rel: f64,
}

/// Compares views with the ground truth frame by frame: ids, sizes and the metric flag are
/// asserted; K (px), pose (4x4 entries) and depth (absolute and relative error over pixels
/// valid in both, validity disagreements counted) accumulate into `m`.
pub fn compare(views: &[RawView], gt: &[GtFrame], m: &mut Maxima) {
    assert_eq!(views.len(), gt.len(), "view count");
    for (v, g) in views.iter().zip(gt) {
        assert_eq!(v.frame_id, g.frame_id);
        assert_eq!((v.width, v.height), (g.width, g.height), "{}", g.frame_id);
        assert_eq!(v.metric, g.metric, "{}: metric flag", g.frame_id);
        let k = v.intrinsics;
        for (a, b) in [k.fx, k.fy, k.cx, k.cy].iter().zip(g.k) {
            m.k_px = m.k_px.max((a - b).abs());
        }
        m.pose = m.pose.max((v.world_from_cam.matrix4() - g.world_from_cam).abs().max());
        match (&v.depth, &g.depth) {
            (None, None) => {}
            (Some(d), Some(gd)) => {
                assert_eq!((d.width(), d.height()), (v.width as usize, v.height as usize));
                assert_eq!(d.data().len(), gd.len());
                for (a, b) in d.data().iter().zip(gd) {
                    if (*a > 0.0) != (*b > 0.0) {
                        m.valid_mismatch += 1;
                    } else if *b > 0.0 {
                        m.depth_pixels += 1;
                        let e = f64::from((a - b).abs());
                        m.depth_abs = m.depth_abs.max(e);
                        m.depth_rel = m.depth_rel.max(e / f64::from(*b));
                    }
                }
            }
            (a, b) => {
                panic!("{}: depth presence {} vs gt {}", g.frame_id, a.is_some(), b.is_some())
            }
        }
        m.frames += 1;
    }
}

/// [`compare`] of the views of `scene` with the ground truth written under `out`; also
/// asserts the views' scene id.
pub fn compare_scene(out: &Path, scene: &str, views: &[RawView]) -> Maxima {
    assert!(views.iter().all(|v| v.scene == scene), "{scene}: scene id");
    let mut m = Maxima::default();
    compare(views, &ground_truth(out, scene), &mut m);
    m
}

/// Inverse depth of `d` at sub-pixel (u, v), bilinear in 1/z (exact on planes), when the four
/// neighbours are valid and within 2% of each other (same surface).
fn inv_depth_at(d: &geloc_core::DepthMap, u: f64, v: f64) -> Option<f64> {
    let (u0, v0) = (u.floor(), v.floor());
    if u0 < 0.0 || v0 < 0.0 {
        return None;
    }
    let (iu, iv) = (u0 as usize, v0 as usize);
    let mut z = [0.0f64; 4];
    for (n, (du, dv)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
        z[n] = f64::from(d.get(iu + du, iv + dv)?);
    }
    let (lo, hi) = z.iter().fold((f64::MAX, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
    if hi > lo * 1.02 {
        return None;
    }
    let (a, b) = (u - u0, v - v0);
    Some((1.0 - a) * (1.0 - b) / z[0] + a * (1.0 - b) / z[1] + (1.0 - a) * b / z[2] + a * b / z[3])
}

/// Median relative depth disagreement between consecutive views (and view 0 vs 2): every 3rd
/// pixel of view i is unprojected with its ingested K and pose, moved into view j and its z
/// compared with view j's ingested depth at the projection (same-surface neighbourhoods
/// only). Points more than 2% behind view j's surface are occluded and left out; points in
/// front of it are kept, so a wrong convention still shows. Returns (median, samples).
pub fn cross_frame(views: &[RawView]) -> (f64, usize) {
    let mut errs = Vec::new();
    let pairs: Vec<(usize, usize)> = (0..views.len().saturating_sub(1))
        .map(|i| (i, i + 1))
        .chain(if views.len() > 2 { Some((0, 2)) } else { None })
        .collect();
    for (i, j) in pairs {
        let (a, b) = (&views[i], &views[j]);
        let (Some(da), Some(db)) = (&a.depth, &b.depth) else { continue };
        let j_from_i: Matrix4<f64> =
            b.world_from_cam.inverse().matrix4() * a.world_from_cam.matrix4();
        for v in (0..da.height()).step_by(3) {
            for u in (0..da.width()).step_by(3) {
                let Some(z) = da.get(u, v).map(f64::from) else { continue };
                let p = a.intrinsics.unproject(u as f64, v as f64, z);
                let h = j_from_i * nalgebra::Vector4::new(p.x, p.y, p.z, 1.0);
                let q = Point3::new(h.x, h.y, h.z);
                let Some(px) = b.intrinsics.project(&q) else { continue };
                if let Some(inv) = inv_depth_at(db, px.x, px.y) {
                    let zb = 1.0 / inv;
                    if q.z <= zb * 1.02 {
                        errs.push((q.z - zb).abs() / zb);
                    }
                }
            }
        }
    }
    if errs.is_empty() {
        return (f64::NAN, 0);
    }
    errs.sort_by(f64::total_cmp);
    (errs[errs.len() / 2], errs.len())
}

/// The Python of the test venv (`$GELOC_VENV`, default `~/.cache/geloc/venv`, as
/// `scripts/py_env.sh` creates it), whose numpy, h5py and gzip write the reference fixtures;
/// a missing venv is a failure that says how to create it.
pub fn venv_python() -> PathBuf {
    let venv = std::env::var_os("GELOC_VENV").map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(std::env::var_os("HOME").expect("HOME is set")).join(".cache/geloc/venv")
    });
    let py = venv.join("bin/python");
    assert!(py.exists(), "python venv missing at {}: run `bash scripts/py_env.sh`", py.display());
    py
}

/// A fresh temporary directory.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// The path of a file inside the layout.
pub fn at(root: &Path, rel: &str) -> PathBuf {
    root.join(rel)
}

/// The same views with every pose replaced by its inverse (a convention mistake): the
/// cross-frame check must flag it.
pub fn with_inverted_poses(views: &[RawView]) -> Vec<RawView> {
    views
        .iter()
        .map(|v| {
            let mut v = v.clone();
            v.world_from_cam = v.world_from_cam.inverse().relabel();
            v
        })
        .collect()
}
