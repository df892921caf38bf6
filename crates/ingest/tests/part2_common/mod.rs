//! Shared checks of the part-2 round-trip tests: read the writers' ground truth
//! (`_geloc_ground_truth/<scene>.json`, see geloc-layouts `part2_util`), ingest a layout with
//! an adapter, compare views with the ground truth, and measure cross-frame depth consistency.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use geloc_ingest::adapter::{Adapter, RawView, SceneItem, Skip};
use geloc_ingest::Limits;
use nalgebra::{Matrix4, Point3};

/// One ground-truth frame.
#[derive(Debug, Clone)]
pub struct GtFrame {
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub k: [f64; 4],
    pub world_from_cam: Matrix4<f64>,
    pub metric: bool,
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
    v["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let k: Vec<f64> =
                f["intrinsics"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let mut m = Matrix4::zeros();
            for (r, row) in f["world_from_cam"].as_array().unwrap().iter().enumerate() {
                for (c, x) in row.as_array().unwrap().iter().enumerate() {
                    m[(r, c)] = x.as_f64().unwrap();
                }
            }
            let depth = f["depth"].as_str().map(|rel| {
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
                metric: f["metric"].as_bool().unwrap(),
                depth,
            }
        })
        .collect()
}

/// Views and skips of every scene under `root`, by scene name.
pub fn ingest(ad: &dyn Adapter, root: &Path) -> Vec<(String, Vec<RawView>, Vec<Skip>)> {
    let l = Limits::default();
    ad.list_scenes(root, &l)
        .unwrap()
        .into_iter()
        .map(|s| {
            let (mut views, mut skips) = (Vec::new(), Vec::new());
            ad.read_scene(&s, &l, &mut |item| {
                match item {
                    SceneItem::View(v) => views.push(*v),
                    SceneItem::Skipped(k) => skips.push(k),
                }
                ControlFlow::Continue(())
            })
            .unwrap_or_else(|e| panic!("scene {}: {e}", s.name));
            (s.name, views, skips)
        })
        .collect()
}

/// Views and skips of one scene (errors returned).
pub fn ingest_scene(
    ad: &dyn Adapter,
    root: &Path,
    scene: &str,
) -> Result<(Vec<RawView>, Vec<Skip>), geloc_ingest::AdapterError> {
    let l = Limits::default();
    let s = ad
        .list_scenes(root, &l)?
        .into_iter()
        .find(|s| s.name == scene)
        .unwrap_or_else(|| panic!("no scene {scene}"));
    let (mut views, mut skips) = (Vec::new(), Vec::new());
    ad.read_scene(&s, &l, &mut |item| {
        match item {
            SceneItem::View(v) => views.push(*v),
            SceneItem::Skipped(k) => skips.push(k),
        }
        ControlFlow::Continue(())
    })?;
    Ok((views, skips))
}

/// Measured maxima of a round trip.
#[derive(Debug, Default, Clone, Copy)]
pub struct Maxima {
    pub views: usize,
    pub k: f64,
    pub pose: f64,
    pub depth_abs: f64,
    pub depth_rel: f64,
    pub cross_median_rel: f64,
}

/// Compares views with the ground truth: K (px), pose (4x4 entries), depth (absolute and
/// relative error over pixels valid in both; validity must agree exactly).
pub fn compare(views: &[RawView], gt: &[GtFrame], m: &mut Maxima) {
    assert_eq!(views.len(), gt.len(), "view count");
    for (v, g) in views.iter().zip(gt) {
        assert_eq!(v.frame_id, g.frame_id);
        assert_eq!((v.width, v.height), (g.width, g.height), "{}", g.frame_id);
        assert_eq!(v.metric, g.metric);
        let k = v.intrinsics;
        for (a, b) in [k.fx, k.fy, k.cx, k.cy].iter().zip(g.k) {
            m.k = m.k.max((a - b).abs());
        }
        m.pose = m.pose.max((v.world_from_cam.matrix4() - g.world_from_cam).abs().max());
        match (&v.depth, &g.depth) {
            (None, None) => {}
            (Some(d), Some(gd)) => {
                assert_eq!(d.data().len(), gd.len());
                for (a, b) in d.data().iter().zip(gd) {
                    assert_eq!(*a > 0.0, *b > 0.0, "validity differs in {}", g.frame_id);
                    if *b > 0.0 {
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
        m.views += 1;
    }
}

fn bilinear(v: &RawView, u: f64, w: f64) -> Option<f64> {
    let d = v.depth.as_ref()?;
    let (u0, v0) = (u.floor(), w.floor());
    if u0 < 0.0 || v0 < 0.0 {
        return None;
    }
    let (x, y) = (u0 as usize, v0 as usize);
    let (a, b) = (u - u0, w - v0);
    let g = |x, y| d.get(x, y).map(f64::from);
    let (p00, p10, p01, p11) = (g(x, y)?, g(x + 1, y)?, g(x, y + 1)?, g(x + 1, y + 1)?);
    let z = p00 * (1.0 - a) * (1.0 - b) + p10 * a * (1.0 - b) + p01 * (1.0 - a) * b + p11 * a * b;
    // Only where the 4 neighbours lie on one surface.
    let (lo, hi) =
        [p00, p10, p01, p11].iter().fold((f64::MAX, 0.0f64), |s, &p| (s.0.min(p), s.1.max(p)));
    (hi - lo < 0.05 * lo).then_some(z)
}

/// Median relative depth error of frame `i`'s pixels (stride 3) unprojected with the ingested
/// K / pose, projected into frame `j`, against `j`'s ingested depth (bilinear, same-surface
/// neighbourhoods only; points more than 2% behind `j`'s surface are occluded and left out),
/// over consecutive frame pairs. Returns (median, samples).
pub fn cross_frame(views: &[RawView]) -> (f64, usize) {
    let mut errs = Vec::new();
    for w in views.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let Some(da) = a.depth.as_ref() else { continue };
        let b_from_world = b.world_from_cam.inverse();
        for y in (0..a.height as usize).step_by(3) {
            for x in (0..a.width as usize).step_by(3) {
                let Some(z) = da.get(x, y) else { continue };
                let pc = a.intrinsics.unproject(x as f64, y as f64, f64::from(z));
                let pw = a.world_from_cam.apply(&Point3::from(pc.coords));
                let pb = b_from_world.apply(&pw);
                let Some(px) = b.intrinsics.project(&pb) else { continue };
                if let Some(zb) = bilinear(b, px.x, px.y) {
                    // Points hidden behind frame j's surface (occluded) are not comparable;
                    // points in front of it are kept, so wrong conventions still show.
                    if pb.z <= zb * 1.02 {
                        errs.push((pb.z - zb).abs() / zb);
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

/// A fresh copy target.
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
