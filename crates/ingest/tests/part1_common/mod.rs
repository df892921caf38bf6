//! Shared round-trip machinery of the part-1 adapter tests: run an adapter on a directory a
//! `geloc_layouts` writer produced, compare the views with the writer's
//! `_geloc_ground_truth/` files, and check cross-frame depth consistency.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::ops::ControlFlow;
use std::path::Path;

use geloc_ingest::adapter::{Adapter, RawView, SceneItem, SceneRef, Skip};
use geloc_ingest::Limits;
use nalgebra::{Matrix4, Point3};
use serde_json::Value;

/// Everything an adapter delivered for one scene.
pub struct Read {
    pub views: Vec<RawView>,
    pub skips: Vec<Skip>,
}

/// Reads one scene fully.
pub fn read_scene(adapter: &dyn Adapter, scene: &SceneRef) -> Read {
    let mut views = Vec::new();
    let mut skips = Vec::new();
    adapter
        .read_scene(scene, &Limits::default(), &mut |item| {
            match item {
                SceneItem::View(v) => views.push(*v),
                SceneItem::Skipped(s) => skips.push(s),
            }
            ControlFlow::Continue(())
        })
        .unwrap();
    Read { views, skips }
}

/// Reads one scene, returning the error if the scene fails.
pub fn try_read_scene(
    adapter: &dyn Adapter,
    scene: &SceneRef,
) -> Result<Read, geloc_ingest::AdapterError> {
    let mut views = Vec::new();
    let mut skips = Vec::new();
    adapter.read_scene(scene, &Limits::default(), &mut |item| {
        match item {
            SceneItem::View(v) => views.push(*v),
            SceneItem::Skipped(s) => skips.push(s),
        }
        ControlFlow::Continue(())
    })?;
    Ok(Read { views, skips })
}

/// Worst deviations over all compared frames.
#[derive(Debug, Default, Clone, Copy)]
pub struct Maxima {
    pub frames: usize,
    pub k_px: f64,
    pub pose: f64,
    pub depth_abs: f64,
    pub depth_rel: f64,
    pub valid_mismatch: usize,
    pub depth_pixels: usize,
}

fn gt_json(out: &Path, scene: &str) -> Value {
    let p = out.join("_geloc_ground_truth").join(format!("{}.json", scene.replace('/', "__")));
    serde_json::from_slice(&std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

/// Loads the exact ground-truth depth of a frame entry.
pub fn gt_depth(out: &Path, frame: &Value) -> Option<Vec<f32>> {
    let rel = frame["depth_f32"].as_str()?;
    let bytes = std::fs::read(out.join("_geloc_ground_truth").join(rel)).unwrap();
    Some(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// Compares the views of `scene` with the ground truth; asserts ids, sizes, metric flag and the
/// valid-depth masks, and returns the maxima (the caller asserts the tolerances).
pub fn compare(out: &Path, scene: &str, views: &[RawView]) -> Maxima {
    let gt = gt_json(out, scene);
    let frames = gt["frames"].as_array().unwrap();
    assert_eq!(views.len(), frames.len(), "{scene}: view count");
    let metric = gt["metric"].as_bool().unwrap();
    let mut m = Maxima::default();
    for (v, f) in views.iter().zip(frames) {
        assert_eq!(v.scene, scene);
        assert_eq!(v.frame_id, f["frame_id"].as_str().unwrap(), "{scene}: frame id");
        assert_eq!(v.width as u64, f["width"].as_u64().unwrap());
        assert_eq!(v.height as u64, f["height"].as_u64().unwrap());
        assert_eq!(v.metric, metric, "{scene}/{}: metric flag", v.frame_id);
        let k: Vec<f64> = f["k"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let kv = [v.intrinsics.fx, v.intrinsics.fy, v.intrinsics.cx, v.intrinsics.cy];
        for (a, b) in kv.iter().zip(&k) {
            m.k_px = m.k_px.max((a - b).abs());
        }
        let pm = v.world_from_cam.matrix4();
        for r in 0..4 {
            for c in 0..4 {
                let g = f["world_from_cam"][r][c].as_f64().unwrap();
                m.pose = m.pose.max((pm[(r, c)] - g).abs());
            }
        }
        match gt_depth(out, f) {
            None => assert!(v.depth.is_none(), "{scene}/{}: unexpected depth", v.frame_id),
            Some(g) => {
                let d = v.depth.as_ref().expect("depth expected");
                assert_eq!((d.width(), d.height()), (v.width as usize, v.height as usize));
                for (a, b) in d.data().iter().zip(&g) {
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
        }
        m.frames += 1;
    }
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

/// Median and count of relative depth disagreements between consecutive views (and view 0 vs
/// 2): unproject every 3rd pixel of view i with its ingested K and pose, transform into view j,
/// compare the predicted z with view j's ingested depth at the projection.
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
                    // Only points that are visible (not occluded) in view j.
                    if (q.z - zb).abs() < 0.05 * zb {
                        errs.push((q.z - zb).abs() / zb);
                    }
                }
            }
        }
    }
    errs.sort_by(|x, y| x.partial_cmp(y).unwrap());
    let n = errs.len();
    (if n == 0 { f64::NAN } else { errs[n / 2] }, n)
}
