//! Candidate pruning: camera embedding, conservative frustum test, and the adaptive
//! nearest-neighbour expansion used by `Candidates::Pruned` with a band lower bound > 0.
//!
//! Expansion: for each view a, its nearest cameras in the embedding are examined in rings of
//! ranks `[0, k)`, `[k, 2k)`, `[2k, 4k)`, ...; every neighbour that passes the frustum test
//! (both directions) is scored exactly. The expansion stops after a ring in which no pair
//! reaches the band's lower bound in both directions (or when the scene is exhausted). The
//! work is therefore about `n k` plus the number of overlapping pairs: linear in the scene
//! size when each view overlaps a bounded number of others, as along trajectories.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Vector3;
use rayon::prelude::*;

use super::{knn, score, MineConfig, MinedPair, Prep};
use crate::views::SceneViews;
use crate::PairsError;

/// Embedding of each camera: (centre / scene scale, weight x unit viewing direction); the
/// scene scale is the median distance of the centres to their mean (1 if that is 0).
pub(super) fn embedding(
    scene: &dyn SceneViews,
    preps: &[&Prep<'_>],
    direction_weight: f64,
) -> Result<Vec<[f64; knn::DIM]>, PairsError> {
    if !(direction_weight.is_finite() && direction_weight >= 0.0) {
        return Err(PairsError::Mining {
            scene: scene.scene().to_string(),
            reason: format!("direction_weight {direction_weight} must be finite and >= 0"),
        });
    }
    let n = preps.len();
    let mean = preps.iter().fold(Vector3::zeros(), |s, p| s + p.centre.coords) / n.max(1) as f64;
    let mut d: Vec<f64> = preps.iter().map(|p| (p.centre.coords - mean).norm()).collect();
    d.sort_by(f64::total_cmp);
    let scale = d.get(n / 2).copied().filter(|&s| s > 1e-12).unwrap_or(1.0);
    Ok(preps
        .iter()
        .map(|p| {
            let c = p.centre.coords / scale;
            let v = p.dir * direction_weight;
            [c.x, c.y, c.z, v.x, v.y, v.z]
        })
        .collect())
}

/// Whether some point of the sphere (world centre, radius) can project into `b` and pass its
/// depth test with relative tolerance `tol`: the sphere must reach inside the four side
/// planes of b's pixel frustum and overlap the z range `[(1 - tol) zmin, (1 + tol) zmax]` of
/// b's valid depth. Conservative: never false for a point that would pass.
pub(super) fn sphere_meets_frustum(
    sphere: (nalgebra::Point3<f64>, f64),
    b: &Prep<'_>,
    tol: f64,
) -> bool {
    let Some((zlo, zhi)) = b.zrange else { return false };
    let (c, r) = sphere;
    let p = b.meta.world_from_cam.inverse().apply(&c);
    let k = &b.meta.k;
    let (w, h) = (b.meta.width as f64, b.meta.height as f64);
    let (xl, xr) = ((-0.5 - k.cx) / k.fx, (w - 0.5 - k.cx) / k.fx);
    let (yt, yb) = ((-0.5 - k.cy) / k.fy, (h - 0.5 - k.cy) / k.fy);
    let side = |n: Vector3<f64>| n.dot(&p.coords) / n.norm() >= -r;
    side(Vector3::new(1.0, 0.0, -xl))
        && side(Vector3::new(-1.0, 0.0, xr))
        && side(Vector3::new(0.0, 1.0, -yt))
        && side(Vector3::new(0.0, -1.0, yb))
        && p.z + r >= (1.0 - tol) * zlo
        && p.z - r <= (1.0 + tol) * zhi
}

fn frustums_meet(a: &Prep<'_>, b: &Prep<'_>, tol: f64) -> bool {
    match (a.sphere, b.sphere) {
        (Some(sa), Some(sb)) => {
            sphere_meets_frustum(sa, b, tol) && sphere_meets_frustum(sb, a, tol)
        }
        _ => false,
    }
}

/// Result of [`adaptive`].
pub(super) struct Adaptive {
    /// Scored pairs, unique, sorted by (id a, id b).
    pub pairs: Vec<MinedPair>,
    /// Unique candidate pairs examined.
    pub candidates: usize,
    /// Score evaluations (pairs that passed the frustum test).
    pub scored: usize,
}

/// The adaptive expansion (module docs). `sorted` are the views in id order, `order` maps
/// those positions to scene indices.
pub(super) fn adaptive(
    scene: &dyn SceneViews,
    sorted: &[&Prep<'_>],
    order: &[usize],
    cfg: &MineConfig,
    k: usize,
    direction_weight: f64,
    lo: f64,
) -> Result<Adaptive, PairsError> {
    let n = sorted.len();
    let k = k.max(1);
    let emb = embedding(scene, sorted, direction_weight)?;
    let tree = knn::KdTree::new(emb.clone());
    let tol = cfg.depth_test.rel_tol;
    let geo = |source| PairsError::Geometry { scene: scene.scene().to_string(), source };
    let mut scores: BTreeMap<(usize, usize), MinedPair> = BTreeMap::new();
    let mut examined: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut active: Vec<usize> = (0..n).collect();
    let (mut start, mut end, mut scored) = (0usize, k, 0usize);
    while !active.is_empty() {
        // Each active view's next ring of neighbours, as (low, high) position pairs.
        let rings: Vec<(Vec<(usize, usize)>, bool)> = active
            .par_iter()
            .map(|&a| {
                let nn = tree.nearest(&emb[a], end.min(n.saturating_sub(1)), a);
                let ring = nn.iter().skip(start).map(|&(_, b)| (a.min(b), a.max(b))).collect();
                (ring, nn.len() < end)
            })
            .collect();
        let mut fresh: Vec<(usize, usize)> = rings
            .iter()
            .flat_map(|r| r.0.iter().copied())
            .filter(|p| !examined.contains(p))
            .collect();
        fresh.sort_unstable();
        fresh.dedup();
        examined.extend(fresh.iter().copied());
        let results: Vec<((usize, usize), MinedPair)> = fresh
            .par_iter()
            .filter(|&&(x, y)| frustums_meet(sorted[x], sorted[y], tol))
            .map(|&(x, y)| {
                score(sorted[x], sorted[y], order[x], order[y], cfg).map(|p| ((x, y), p))
            })
            .collect::<Result<_, _>>()
            .map_err(geo)?;
        scored += results.len();
        scores.extend(results);
        let keeper = |p: &(usize, usize)| {
            scores.get(p).is_some_and(|s| s.overlap_ab >= lo && s.overlap_ba >= lo)
        };
        active = active
            .iter()
            .zip(&rings)
            .filter(|(_, (ring, exhausted))| !exhausted && ring.iter().any(keeper))
            .map(|(&a, _)| a)
            .collect();
        start = end;
        end = end.saturating_mul(2);
    }
    Ok(Adaptive { pairs: scores.into_values().collect(), candidates: examined.len(), scored })
}
