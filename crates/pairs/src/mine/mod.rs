//! Covisibility mining inside one scene.
//!
//! For a candidate pair (a, b) the score is computed exactly with `geloc-corr3d2d`: the
//! fraction of view a's valid stride-8 points that project into view b and pass the depth
//! test against b's depth (`overlap_ab`), the same from b to a (`overlap_ba`), the counts of
//! those points (`corr_ab`, `corr_ba`), the rotation angle between the cameras and the
//! baseline (distance between centres, scene units).
//!
//! Candidates ([`Candidates`]):
//! * `Pruned` (default): each view's `k` nearest cameras in the embedding
//!   (centre / scene scale, `direction_weight` x unit viewing direction) — a kd-tree, so the
//!   cost is ~linear in the number of views — then, when the keep band's lower bound is > 0,
//!   a conservative frustum test in both directions: the bounding sphere of one view's valid
//!   points must meet the other's pixel frustum and the depth range its depth test accepts.
//!   The frustum test never removes a pair whose overlaps can both be > 0; only the k-nearest
//!   step is approximate.
//! * `All`: every pair (brute force, the reference for tests).
//! * `FrameGap`: CO3D / WildRGB-D parity (datasets.md §1.4, §1.7): positions i < j in id
//!   order with `0 < j - i <= max_gap` and `(j - i) % step == 0` (DUSt3R: 30 and 5, 495 pairs
//!   for 100 frames). DUSt3R's per-draw ±4 jitter is a load-time choice and is not applied.
//! * `GroupFirst`: Habitat parity (§1.2): views in id order form groups of `group` (DUSt3R:
//!   5-view batches); the first view of each group is paired with each other view of it.
//!
//! [`Keep`]: `Band { lo, hi }` keeps pairs with both overlaps in `[lo, hi]` (default
//! `[0.1, 0.9]`: enough shared content, not a near-duplicate); `All` keeps every candidate
//! (the default of the parity rules, as DUSt3R takes their pairs unfiltered). Views without
//! depth can only be paired by the parity rules; their overlaps are NaN.
//!
//! Output: pairs oriented so that `id(a) < id(b)`, sorted by (id a, id b); scoring runs on
//! rayon and the result does not depend on the thread count.

pub mod knn;
mod prune;

use std::borrow::Cow;

use geloc_core::transform::cam2_from_cam1;
use geloc_core::{Cam2FromCam1, DepthMap, WorldFromCam};
use geloc_corr3d2d::{
    gt_correspondences, unproject_grid, DepthTestConfig, GridPoints, UnprojectConfig,
};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::views::{SceneViews, ViewMeta};
use crate::PairsError;

/// How candidate pairs are generated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Candidates {
    /// Every pair.
    All,
    /// k nearest cameras by centre and viewing direction, then the frustum test.
    Pruned {
        /// Neighbours per view.
        k: usize,
        /// Weight of the unit viewing direction against centre / scene scale.
        direction_weight: f64,
    },
    /// CO3D / WildRGB-D frame-gap combinations.
    FrameGap {
        /// Largest position gap.
        max_gap: usize,
        /// Gaps must be multiples of this.
        step: usize,
    },
    /// Habitat: first view of each group with every other view of the group.
    GroupFirst {
        /// Group size.
        group: usize,
    },
}

/// Which scored pairs are kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Keep {
    /// Both overlaps in `[lo, hi]`.
    Band {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Every candidate.
    All,
}

/// Mining settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MineConfig {
    /// Candidate generation.
    pub candidates: Candidates,
    /// Kept pairs.
    pub keep: Keep,
    /// Stride-8 unprojection depth range.
    pub unproject: UnprojectConfig,
    /// Depth test tolerance.
    pub depth_test: DepthTestConfig,
}

impl Default for MineConfig {
    /// `Pruned { k: 48, direction_weight: 1.0 }`, band `[0.1, 0.9]`, corr3d2d's defaults.
    fn default() -> Self {
        Self {
            candidates: Candidates::Pruned { k: 24, direction_weight: 1.0 },
            keep: Keep::Band { lo: 0.1, hi: 0.9 },
            unproject: UnprojectConfig::default(),
            depth_test: DepthTestConfig::default(),
        }
    }
}

impl MineConfig {
    /// DUSt3R's CO3D / WildRGB-D pairs: gaps 5, 10, ..., 30, all kept.
    pub fn co3d_parity() -> Self {
        Self {
            candidates: Candidates::FrameGap { max_gap: 30, step: 5 },
            keep: Keep::All,
            ..Self::default()
        }
    }
    /// DUSt3R's Habitat pairs: view 0 of each 5-view batch with views 1..4, all kept.
    pub fn habitat_parity() -> Self {
        Self { candidates: Candidates::GroupFirst { group: 5 }, keep: Keep::All, ..Self::default() }
    }
}

/// One scored pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinedPair {
    /// Index of view a in the scene (`id(a) < id(b)`).
    pub a: usize,
    /// Index of view b in the scene.
    pub b: usize,
    /// Consistent a points / valid a points (NaN without depth).
    pub overlap_ab: f64,
    /// Consistent b points / valid b points (NaN without depth).
    pub overlap_ba: f64,
    /// Valid stride-8 points of a that land in b and pass the depth test.
    pub corr_ab: u32,
    /// Same from b to a.
    pub corr_ba: u32,
    /// Angle of the relative rotation, degrees.
    pub rotation_deg: f64,
    /// Distance between the camera centres, scene units.
    pub baseline: f64,
    /// Buckets both views serve (see [`crate::plan::bucket_bit`]).
    pub buckets: u8,
}

/// Counts of one mining run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MineStats {
    /// Views in the scene.
    pub views: usize,
    /// Candidate pairs generated.
    pub candidates: usize,
    /// Pairs scored (after the frustum test).
    pub scored: usize,
    /// Pairs kept.
    pub kept: usize,
    /// Views left out of covisibility mining because they have no depth (counted, never
    /// silently dropped; e.g. MegaDepth's mask-only h5 files).
    pub without_depth: usize,
}

struct Prep<'a> {
    meta: Cow<'a, ViewMeta>,
    depth: Option<Cow<'a, DepthMap>>,
    grid: Option<GridPoints>,
    centre: Point3<f64>,
    dir: Vector3<f64>,
    /// World bounding sphere of the valid grid points (centre, radius).
    sphere: Option<(Point3<f64>, f64)>,
    /// Valid depth range of the whole depth map.
    zrange: Option<(f64, f64)>,
}

fn mining_err(scene: &dyn SceneViews, reason: String) -> PairsError {
    PairsError::Mining { scene: scene.scene().to_string(), reason }
}

fn prepare<'a>(
    scene: &'a dyn SceneViews,
    i: usize,
    cfg: &MineConfig,
) -> Result<Prep<'a>, PairsError> {
    let meta = scene.meta(i)?;
    let depth = scene.depth(i)?;
    let geo = |source| PairsError::Geometry { scene: scene.scene().to_string(), source };
    let grid = match &depth {
        Some(d) => {
            if d.width() != meta.width || d.height() != meta.height {
                return Err(mining_err(
                    scene,
                    format!(
                        "view {}: depth {}x{} differs from image {}x{}",
                        meta.id,
                        d.width(),
                        d.height(),
                        meta.width,
                        meta.height
                    ),
                ));
            }
            Some(unproject_grid(d, &meta.k, &cfg.unproject).map_err(geo)?)
        }
        None => None,
    };
    let w = &meta.world_from_cam;
    let centre = Point3::from(w.translation());
    let dir = w.apply_vector(&Vector3::z());
    let sphere = grid.as_ref().and_then(|g| {
        let pts: Vec<Point3<f64>> = g
            .points
            .iter()
            .zip(&g.valid)
            .filter(|(_, &v)| v)
            .map(|(p, _)| w.apply(&Point3::new(p[0], p[1], p[2])))
            .collect();
        if pts.is_empty() {
            return None;
        }
        let c = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / pts.len() as f64;
        let r = pts.iter().map(|p| (p.coords - c).norm()).fold(0.0, f64::max);
        Some((Point3::from(c), r))
    });
    let zrange = depth.as_ref().and_then(|d| {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for &z in d.data().iter().filter(|&&z| z > 0.0) {
            lo = lo.min(f64::from(z));
            hi = hi.max(f64::from(z));
        }
        (hi > 0.0).then_some((lo, hi))
    });
    Ok(Prep { meta, depth, grid, centre, dir, sphere, zrange })
}

fn candidates(
    scene: &dyn SceneViews,
    preps: &[&Prep<'_>],
    cfg: &MineConfig,
) -> Result<Vec<(usize, usize)>, PairsError> {
    let n = preps.len();
    let mut out: Vec<(usize, usize)> = match cfg.candidates {
        Candidates::All => (0..n).flat_map(|a| (a + 1..n).map(move |b| (a, b))).collect(),
        Candidates::FrameGap { max_gap, step } => {
            let step = step.max(1);
            (0..n)
                .flat_map(|a| {
                    (a + step..=(a + max_gap).min(n.saturating_sub(1)))
                        .step_by(step)
                        .map(move |b| (a, b))
                })
                .collect()
        }
        Candidates::GroupFirst { group } => {
            let g = group.max(1);
            (0..n).step_by(g).flat_map(|a| (a + 1..(a + g).min(n)).map(move |b| (a, b))).collect()
        }
        Candidates::Pruned { k, direction_weight } => {
            let emb = prune::embedding(scene, preps, direction_weight)?;
            let tree = knn::KdTree::new(emb.clone());
            let per: Vec<Vec<(usize, usize)>> = (0..n)
                .into_par_iter()
                .map(|a| {
                    tree.nearest(&emb[a], k, a)
                        .into_iter()
                        .map(|(_, b)| (a.min(b), a.max(b)))
                        .collect()
                })
                .collect();
            per.into_iter().flatten().collect()
        }
    };
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

fn score(
    a: &Prep<'_>,
    b: &Prep<'_>,
    ia: usize,
    ib: usize,
    cfg: &MineConfig,
) -> Result<MinedPair, geloc_corr3d2d::Corr3d2dError> {
    let (wa, wb): (&WorldFromCam, &WorldFromCam) = (&a.meta.world_from_cam, &b.meta.world_from_cam);
    let b_from_a = cam2_from_cam1(wa, wb);
    let r = b_from_a.rotation();
    let cos = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let mut pair = MinedPair {
        a: ia,
        b: ib,
        overlap_ab: f64::NAN,
        overlap_ba: f64::NAN,
        corr_ab: 0,
        corr_ba: 0,
        rotation_deg: cos.acos().to_degrees(),
        baseline: (a.centre - b.centre).norm(),
        buckets: a.meta.bucket_mask() & b.meta.bucket_mask(),
    };
    if let (Some(ga), Some(gb), Some(da), Some(db)) = (&a.grid, &b.grid, &a.depth, &b.depth) {
        let ab = gt_correspondences(ga, &b_from_a, &b.meta.k, db, &cfg.depth_test)?.num_valid();
        let a_from_b: Cam2FromCam1 = b_from_a.inverse().relabel();
        let ba = gt_correspondences(gb, &a_from_b, &a.meta.k, da, &cfg.depth_test)?.num_valid();
        let ratio = |c: usize, g: &GridPoints| match g.num_valid() {
            0 => 0.0,
            v => c as f64 / v as f64,
        };
        pair.overlap_ab = ratio(ab, ga);
        pair.overlap_ba = ratio(ba, gb);
        pair.corr_ab = u32::try_from(ab).unwrap_or(u32::MAX);
        pair.corr_ba = u32::try_from(ba).unwrap_or(u32::MAX);
    }
    Ok(pair)
}

/// Mine the pairs of one scene (see the module docs).
pub fn mine_scene(
    scene: &dyn SceneViews,
    cfg: &MineConfig,
) -> Result<(Vec<MinedPair>, MineStats), PairsError> {
    let n = scene.len();
    let preps: Vec<Prep<'_>> =
        (0..n).into_par_iter().map(|i| prepare(scene, i, cfg)).collect::<Result<_, _>>()?;
    // Work in id order: sorted positions -> scene indices.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&x, &y| preps[x].meta.id.cmp(&preps[y].meta.id));
    if let Some(w) = order.windows(2).find(|w| preps[w[0]].meta.id == preps[w[1]].meta.id) {
        return Err(mining_err(scene, format!("duplicate view id {:?}", preps[w[0]].meta.id)));
    }
    let needs_depth = matches!(cfg.candidates, Candidates::All | Candidates::Pruned { .. });
    let mut without_depth = 0;
    if needs_depth {
        // Views without depth cannot be scored by covisibility: leave them out and count them.
        // A scene in which no view has depth is an error (import pairs or use a parity rule).
        let before = order.len();
        order.retain(|&i| preps[i].depth.is_some());
        without_depth = before - order.len();
        if order.is_empty() && before > 0 {
            return Err(mining_err(
                scene,
                "no view has depth; covisibility mining needs depth (import pairs or use a \
                 parity rule)"
                    .to_string(),
            ));
        }
    }
    let sorted: Vec<&Prep<'_>> = order.iter().map(|&i| &preps[i]).collect();
    let (lo, hi) = match cfg.keep {
        Keep::Band { lo, hi } => (lo, hi),
        Keep::All => (f64::NEG_INFINITY, f64::INFINITY),
    };
    let in_band = |p: &MinedPair| match cfg.keep {
        Keep::All => true,
        Keep::Band { .. } => {
            p.overlap_ab >= lo && p.overlap_ab <= hi && p.overlap_ba >= lo && p.overlap_ba <= hi
        }
    };
    let geo = |source| PairsError::Geometry { scene: scene.scene().to_string(), source };
    if let (Candidates::Pruned { k, direction_weight }, true) = (cfg.candidates, lo > 0.0) {
        let run = prune::adaptive(scene, &sorted, &order, cfg, k, direction_weight, lo)?;
        let out: Vec<MinedPair> = run.pairs.into_iter().filter(in_band).collect();
        let stats = MineStats {
            views: n,
            candidates: run.candidates,
            scored: run.scored,
            kept: out.len(),
            without_depth,
        };
        return Ok((out, stats));
    }
    let cand = candidates(scene, &sorted, cfg)?;
    let scored: Vec<MinedPair> = cand
        .par_iter()
        .map(|&(a, b)| score(sorted[a], sorted[b], order[a], order[b], cfg))
        .collect::<Result<_, _>>()
        .map_err(geo)?;
    let out: Vec<MinedPair> = scored.into_iter().filter(in_band).collect();
    let stats = MineStats {
        views: n,
        candidates: cand.len(),
        scored: cand.len(),
        kept: out.len(),
        without_depth,
    };
    Ok((out, stats))
}
