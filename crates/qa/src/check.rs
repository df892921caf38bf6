//! The per-pair checker.
//!
//! For a pair (view a = 1, view b = 2) with `cam2_from_cam1 = inv(world_from_cam_b) *
//! world_from_cam_a`:
//!
//! * **depth consistency, both directions**: every valid grid point of one view is moved into
//!   the other camera and projected; it is *tested* when its pixel falls inside the other
//!   view's grid (between four valid grid points that do not straddle a depth edge, see
//!   [`Thresholds::edge_ratio`]); the other view's depth there is the bilinear interpolation
//!   of the four corners' **inverse** depths (exact on planes), and the relative error is
//!   `|z - d| / d`. A tested point is *consistent* when that error is `<= rel_tol`.
//! * **sparse depth** (a view whose [`crate::GridView::dense_fraction`] is below
//!   [`crate::Thresholds::min_dense_fraction`], e.g. lidar): points are tested against the
//!   grid point of the cell they land in (the trainer's test) instead of the interpolation,
//!   and the pair's recorded pair-table overlaps are not compared (`docs/QA.md`).
//! * **overlap** a->b = consistent / valid points of a (and b->a), the pair-table quantity;
//!   **in-grid fraction** = tested / valid points (the covisibility, ignoring depth).
//! * **depth-consistency ratio** = consistent / tested over both directions; **median relative
//!   depth error** over the consistent points of both directions (sub-tolerance precision).
//! * **valid correspondences**: `geloc_train::correspondences` (the trainer's stride-8 depth
//!   test, a->b); the GCR terms apply when there are more than `gcr_min`.
//! * **pose recovery**: [`crate::recover`].
//! * **flags** ([`Flag`]).

use geloc_core::transform::cam2_from_cam1;
use geloc_core::Cam2FromCam1;
use geloc_corr3d2d::DepthTestConfig;
use nalgebra::Point3;
use rayon::prelude::*;

use crate::config::QaConfig;
use crate::recover::{recover, Recovery};
use crate::{GridView, QaError};

/// One problem the checker found with a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Flag {
    /// A view has no depth (the GCR terms and the geometric checks are skipped).
    NoDepth,
    /// Too few points of either view land on the other view's grid.
    LowOverlap,
    /// Depth of the two views disagrees under the stored poses and intrinsics.
    InconsistentDepth,
    /// Too little baseline or pixel spread to determine the pose.
    DegenerateGeometry,
    /// The robust weighted RANSAC did not recover the ground-truth pose.
    FailedRecovery,
    /// A metric view's median depth is outside the plausible range (unit error).
    DepthRange,
    /// Principal point far from the image centre (K of another resolution) or fx/fy differ.
    BadIntrinsics,
    /// A pair-table row disagrees with the training shards: a view is missing, the shards
    /// serve none of the row's buckets, or the recorded overlaps differ from the recomputed
    /// ones (swapped views, stale table).
    TableMismatch,
}

impl Flag {
    /// Every flag in bit order.
    pub const ALL: [Flag; 8] = [
        Flag::NoDepth,
        Flag::LowOverlap,
        Flag::InconsistentDepth,
        Flag::DegenerateGeometry,
        Flag::FailedRecovery,
        Flag::DepthRange,
        Flag::BadIntrinsics,
        Flag::TableMismatch,
    ];

    /// Bit of the flag in [`PairCheck::flags`].
    pub fn bit(self) -> u32 {
        1 << (self as u32)
    }

    /// snake_case name (parquet, HTML, gates).
    pub fn name(self) -> &'static str {
        match self {
            Flag::NoDepth => "no_depth",
            Flag::LowOverlap => "low_overlap",
            Flag::InconsistentDepth => "inconsistent_depth",
            Flag::DegenerateGeometry => "degenerate_geometry",
            Flag::FailedRecovery => "failed_recovery",
            Flag::DepthRange => "depth_range",
            Flag::BadIntrinsics => "bad_intrinsics",
            Flag::TableMismatch => "table_mismatch",
        }
    }

    /// The gate of this flag in `cfg`.
    pub fn gate(self, cfg: &crate::Gates) -> f64 {
        match self {
            Flag::NoDepth => cfg.no_depth,
            Flag::LowOverlap => cfg.low_overlap,
            Flag::InconsistentDepth => cfg.inconsistent_depth,
            Flag::DegenerateGeometry => cfg.degenerate_geometry,
            Flag::FailedRecovery => cfg.failed_recovery,
            Flag::DepthRange => cfg.depth_range,
            Flag::BadIntrinsics => cfg.bad_intrinsics,
            Flag::TableMismatch => cfg.table_mismatch,
        }
    }
}

/// What a pair table recorded for the pair (for the `table_mismatch` check). The recorded
/// overlaps are compared with [`PairCheck::corr_overlap_ab`] / [`PairCheck::corr_overlap_ba`]
/// (the same definition as the miner's: depth-tested stride-8 correspondences / valid points);
/// pass an entry only when the delivered views show (nearly) all of their stored images, since
/// a bucket crop changes the overlaps (see `crate::shards`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableEntry {
    /// Recorded overlap a->b.
    pub overlap_ab: f64,
    /// Recorded overlap b->a.
    pub overlap_ba: f64,
}

/// The checker's result for one pair (one parquet row; schema in `docs/QA.md`).
#[derive(Debug, Clone, PartialEq)]
pub struct PairCheck {
    /// Dataset of view a.
    pub dataset: String,
    /// Scene of view a.
    pub scene: String,
    /// Key of view a.
    pub view_a: String,
    /// Key of view b.
    pub view_b: String,
    /// Bucket short side the pair was checked at (0 when unknown).
    pub bucket: u32,
    /// Bit set of [`Flag`]s.
    pub flags: u32,
    /// Consistent / valid points a->b.
    pub overlap_ab: f64,
    /// Consistent / valid points b->a.
    pub overlap_ba: f64,
    /// Tested (in-grid) / valid points a->b.
    pub in_grid_ab: f64,
    /// Tested (in-grid) / valid points b->a.
    pub in_grid_ba: f64,
    /// Valid ground-truth correspondences a->b (trainer's stride-8 test).
    pub valid_corr: u32,
    /// `valid_corr > gcr_min`.
    pub gcr_applies: bool,
    /// Trainer's depth-tested correspondences a->b / valid points of a (the pair-table
    /// definition of overlap; NaN when not computed).
    pub corr_overlap_ab: f64,
    /// The same b->a.
    pub corr_overlap_ba: f64,
    /// Overlap a->b recorded by the pair table the pair was compared with (NaN: no table
    /// row, or not compared because a delivered view is cropped).
    pub table_overlap_ab: f64,
    /// Overlap b->a recorded by the pair table (NaN likewise).
    pub table_overlap_ba: f64,
    /// Points tested for depth consistency, both directions.
    pub tested: u32,
    /// Consistent / tested, both directions (NaN when nothing was tested).
    pub depth_consistency: f64,
    /// Median relative depth error of the consistent points (NaN when none).
    pub median_rel_depth_err: f64,
    /// Median relative depth error of all tested points (NaN when none).
    pub median_rel_depth_err_all: f64,
    /// Median depth of view a's valid points.
    pub median_depth_a: f64,
    /// Median depth of view b's valid points.
    pub median_depth_b: f64,
    /// Ground-truth relative rotation angle, degrees.
    pub gt_rotation_deg: f64,
    /// Distance between the camera centres, scene units.
    pub baseline: f64,
    /// Pose recovery results.
    pub recovery: Recovery,
}

impl PairCheck {
    /// A row for a pair whose geometry was not checked (a view is missing): ids, `bucket`,
    /// `flags` and NaN everywhere else.
    pub fn unchecked(dataset: &str, scene: &str, view_a: &str, view_b: &str, flags: u32) -> Self {
        Self {
            dataset: dataset.into(),
            scene: scene.into(),
            view_a: view_a.into(),
            view_b: view_b.into(),
            bucket: 0,
            flags,
            overlap_ab: f64::NAN,
            overlap_ba: f64::NAN,
            in_grid_ab: f64::NAN,
            in_grid_ba: f64::NAN,
            valid_corr: 0,
            gcr_applies: false,
            corr_overlap_ab: f64::NAN,
            corr_overlap_ba: f64::NAN,
            table_overlap_ab: f64::NAN,
            table_overlap_ba: f64::NAN,
            tested: 0,
            depth_consistency: f64::NAN,
            median_rel_depth_err: f64::NAN,
            median_rel_depth_err_all: f64::NAN,
            median_depth_a: f64::NAN,
            median_depth_b: f64::NAN,
            gt_rotation_deg: f64::NAN,
            baseline: f64::NAN,
            recovery: Recovery::skipped(),
        }
    }

    /// Whether `f` is set.
    pub fn has(&self, f: Flag) -> bool {
        self.flags & f.bit() != 0
    }

    /// Names of the set flags, comma-separated, in bit order.
    pub fn flag_names(&self) -> String {
        Flag::ALL.iter().filter(|f| self.has(**f)).map(|f| f.name()).collect::<Vec<_>>().join(",")
    }
}

/// One direction's statistics.
#[derive(Debug, Default)]
struct Direction {
    valid: usize,
    tested: usize,
    consistent: usize,
    /// Inconsistent tested points in front of the other view's surface (`z < d`): free-space
    /// violations, impossible for correct geometry. Points behind it are occluded, not wrong.
    in_front: usize,
    /// Relative errors of the tested points.
    errors: Vec<f64>,
}

/// Median of a list (NaN when empty); NaN entries sort last.
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Inverse-depth bilinear interpolation of `view`'s grid at pixel (u, v); `None` outside the
/// grid, at invalid corners, or across a depth edge.
fn interp_depth(view: &GridView, u: f64, v: f64, edge_ratio: f64) -> Option<f64> {
    let gx = (u - 4.0) / 8.0;
    let gy = (v - 4.0) / 8.0;
    if !(gx >= 0.0 && gy >= 0.0) {
        return None;
    }
    let (c0, r0) = (gx.floor() as usize, gy.floor() as usize);
    if c0 + 1 >= view.cols || r0 + 1 >= view.rows {
        return None;
    }
    let (fx, fy) = (gx - c0 as f64, gy - r0 as f64);
    let mut inv = [0.0f64; 4];
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for (j, (dr, dc)) in [(0, 0), (0, 1), (1, 0), (1, 1)].into_iter().enumerate() {
        let i = (r0 + dr) * view.cols + c0 + dc;
        if !*view.valid.get(i)? {
            return None;
        }
        let z = view.points.get(i)?[2];
        if !(z > 0.0) {
            return None;
        }
        lo = lo.min(z);
        hi = hi.max(z);
        inv[j] = 1.0 / z;
    }
    if hi > edge_ratio * lo {
        return None;
    }
    let top = inv[0] * (1.0 - fx) + inv[1] * fx;
    let bottom = inv[2] * (1.0 - fx) + inv[3] * fx;
    let w = top * (1.0 - fy) + bottom * fy;
    (w > 0.0).then(|| 1.0 / w)
}

/// Depth of `view`'s grid cell holding pixel (u, v), the trainer's lookup
/// (`geloc_train::correspondences`: cell `(floor(v + 0.5) / 8, floor(u + 0.5) / 8)`); `None`
/// outside the image, at an invalid cell, or at a depth edge: a valid neighbour cell (of the
/// 3 x 3 around it) whose depth differs by more than `edge_ratio` (the sparse analogue of
/// the four-corner edge test: the cell's point may lie on the other side of the edge).
fn cell_depth(view: &GridView, u: f64, v: f64, edge_ratio: f64) -> Option<f64> {
    let (pu, pv) = ((u + 0.5).floor(), (v + 0.5).floor());
    if !(pu >= 0.0 && pv >= 0.0 && pu < view.width as f64 && pv < view.height as f64) {
        return None;
    }
    let (rows, cols) = (view.rows, view.cols);
    let (r, c) = (
        ((pv as usize) / 8).min(rows.checked_sub(1)?),
        ((pu as usize) / 8).min(cols.checked_sub(1)?),
    );
    let depth_at = |r: usize, c: usize| {
        let i = r * cols + c;
        let z = view.points.get(i)?[2];
        (*view.valid.get(i)? && z > 0.0).then_some(z)
    };
    let z = depth_at(r, c)?;
    for nr in r.saturating_sub(1)..=(r + 1).min(rows - 1) {
        for nc in c.saturating_sub(1)..=(c + 1).min(cols - 1) {
            if let Some(n) = depth_at(nr, nc) {
                if n > edge_ratio * z || z > edge_ratio * n {
                    return None;
                }
            }
        }
    }
    Some(z)
}

/// One direction's depth test; `sparse_dst`: the destination's depth is sparse (see
/// [`crate::Thresholds::min_dense_fraction`]), so points are tested against the grid point of
/// the cell they land in (the trainer's test) instead of an interpolation of four valid
/// corners, which sparse depth almost never has.
fn direction(
    src: &GridView,
    dst: &GridView,
    pose: &Cam2FromCam1,
    cfg: &QaConfig,
    sparse_dst: bool,
) -> Direction {
    let t = &cfg.thresholds;
    let mut d = Direction::default();
    for (p, &ok) in src.points.iter().zip(&src.valid) {
        if !ok {
            continue;
        }
        d.valid += 1;
        let q = pose.apply(&Point3::new(p[0], p[1], p[2]));
        let Some(px) = dst.k.project(&q) else { continue };
        let depth = if sparse_dst {
            cell_depth(dst, px.x, px.y, t.edge_ratio)
        } else {
            interp_depth(dst, px.x, px.y, t.edge_ratio)
        };
        let Some(depth) = depth else { continue };
        d.tested += 1;
        let e = (q.z - depth).abs() / depth;
        if e <= t.rel_tol {
            d.consistent += 1;
        } else if q.z < depth {
            d.in_front += 1;
        }
        d.errors.push(e);
    }
    d
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

fn intrinsics_bad(v: &GridView, max_off: f64) -> bool {
    let (w, h) = (v.width as f64, v.height as f64);
    let cx = (v.k.cx + 0.5) / w - 0.5;
    let cy = (v.k.cy + 0.5) / h - 0.5;
    let aspect = v.k.fx / v.k.fy;
    cx.abs() > max_off || cy.abs() > max_off || !(0.9..=1.1).contains(&aspect)
}

fn depth_out_of_range(v: &GridView, med: f64, cfg: &QaConfig) -> bool {
    let t = &cfg.thresholds;
    v.metric && med.is_finite() && (med < t.min_metric_depth || med > t.max_metric_depth)
}

/// Check one pair at bucket short side `bucket` (0 when unknown); `table` is what a pair
/// table recorded for it, if any.
pub fn check_pair(
    a: &GridView,
    b: &GridView,
    bucket: u32,
    table: Option<TableEntry>,
    cfg: &QaConfig,
) -> Result<PairCheck, QaError> {
    a.validate()?;
    b.validate()?;
    let t = &cfg.thresholds;
    let pose = cam2_from_cam1(&a.world_from_cam, &b.world_from_cam);
    let inv: Cam2FromCam1 = pose.inverse().relabel();
    let baseline = (a.world_from_cam.translation() - b.world_from_cam.translation()).norm();
    let gt_rotation_deg =
        geloc_core::metrics::rotation_error_deg(&pose.rotation(), &nalgebra::Matrix3::identity());
    let mut flags = 0u32;
    let mut set = |f: Flag| flags |= f.bit();
    if intrinsics_bad(a, t.max_principal_offset) || intrinsics_bad(b, t.max_principal_offset) {
        set(Flag::BadIntrinsics);
    }
    let (med_a, med_b) = (a.median_depth(), b.median_depth());
    let mut out = PairCheck::unchecked(&a.dataset, &a.scene, &a.key, &b.key, 0);
    out.bucket = bucket;
    out.median_depth_a = med_a;
    out.median_depth_b = med_b;
    out.gt_rotation_deg = gt_rotation_deg;
    out.baseline = baseline;
    if let Some(e) = table {
        out.table_overlap_ab = e.overlap_ab;
        out.table_overlap_ba = e.overlap_ba;
    }
    if !a.has_depth || !b.has_depth || a.num_valid() == 0 || b.num_valid() == 0 {
        set(Flag::NoDepth);
        out.flags = flags;
        return Ok(out);
    }
    if depth_out_of_range(a, med_a, cfg) || depth_out_of_range(b, med_b, cfg) {
        set(Flag::DepthRange);
    }
    let (dense_a, dense_b) =
        (a.dense_fraction() >= t.min_dense_fraction, b.dense_fraction() >= t.min_dense_fraction);
    let ab = direction(a, b, &pose, cfg, !dense_b);
    let ba = direction(b, a, &inv, cfg, !dense_a);
    out.overlap_ab = ratio(ab.consistent, ab.valid);
    out.overlap_ba = ratio(ba.consistent, ba.valid);
    out.in_grid_ab = ratio(ab.tested, ab.valid);
    out.in_grid_ba = ratio(ba.tested, ba.valid);
    let tested = ab.tested + ba.tested;
    out.tested = u32::try_from(tested).unwrap_or(u32::MAX);
    // Occlusion-aware: points behind the other view's surface are occluded there and say
    // nothing about the geometry; consistent points against free-space violations do.
    let decided = ab.consistent + ba.consistent + ab.in_front + ba.in_front;
    if decided > 0 {
        out.depth_consistency = ratio(ab.consistent + ba.consistent, decided);
    }
    let consistent_errs: Vec<f64> =
        ab.errors.iter().chain(&ba.errors).copied().filter(|e| *e <= t.rel_tol).collect();
    out.median_rel_depth_err = median(consistent_errs);
    out.median_rel_depth_err_all = median(ab.errors.into_iter().chain(ba.errors).collect());
    if out.in_grid_ab.min(out.in_grid_ba) < t.min_overlap {
        set(Flag::LowOverlap);
    }
    // The per-cell test of sparse depth compares a point with another lidar point up to half a
    // cell away: its error says how much the surface tilts over 4 px, not how precise the
    // depth is, so the median-precision criterion needs dense depth in both views.
    let median_applies =
        dense_a && dense_b && out.overlap_ab.min(out.overlap_ba) >= t.min_overlap_for_median;
    if decided >= t.min_tested
        && (out.depth_consistency < t.min_consistency
            || (median_applies && !(out.median_rel_depth_err <= t.max_median_rel_err)))
    {
        set(Flag::InconsistentDepth);
    }
    // Ground-truth correspondences exactly as the trainer forms them.
    let p1: Vec<f32> = a.points.iter().flatten().map(|&x| x as f32).collect();
    let p2: Vec<f32> = b.points.iter().flatten().map(|&x| x as f32).collect();
    let v1: Vec<u8> = a.valid.iter().map(|&v| u8::from(v)).collect();
    let v2: Vec<u8> = b.valid.iter().map(|&v| u8::from(v)).collect();
    let g1 = geloc_train::Grid { rows: a.rows, cols: a.cols, points: &p1, valid: &v1 };
    let g2 = geloc_train::Grid { rows: b.rows, cols: b.cols, points: &p2, valid: &v2 };
    let corr = geloc_train::correspondences(
        &g1,
        &g2,
        &pose,
        &b.k,
        &DepthTestConfig { rel_tol: t.rel_tol },
    )?;
    out.valid_corr = u32::try_from(corr.num_depth_ok()).unwrap_or(u32::MAX);
    out.gcr_applies = corr.num_depth_ok() > t.gcr_min;
    let corr_ba = geloc_train::correspondences(
        &g2,
        &g1,
        &inv,
        &a.k,
        &DepthTestConfig { rel_tol: t.rel_tol },
    )?;
    out.corr_overlap_ab = ratio(corr.num_depth_ok(), ab.valid);
    out.corr_overlap_ba = ratio(corr_ba.num_depth_ok(), ba.valid);
    // Sparse depth (lidar): the miner's full-resolution test and the trainer's grid test
    // sample it at different pixels, so their overlaps are not comparable; not compared, and
    // the recorded values are not reported as compared (NaN).
    let dense = dense_a && dense_b;
    if !dense {
        out.table_overlap_ab = f64::NAN;
        out.table_overlap_ba = f64::NAN;
    }
    if let Some(e) = table.filter(|e| dense && e.overlap_ab.is_finite() && e.overlap_ba.is_finite())
    {
        // NaN recorded overlaps (imported pairs, not computed) are not compared.
        let d1 = (e.overlap_ab - out.corr_overlap_ab).abs();
        let d2 = (e.overlap_ba - out.corr_overlap_ba).abs();
        if !(d1 <= t.max_table_overlap_diff && d2 <= t.max_table_overlap_diff) {
            set(Flag::TableMismatch);
        }
    }
    let mut pts = Vec::new();
    let mut pix = Vec::new();
    for (i, &ok) in corr.depth_ok.iter().enumerate() {
        if ok != 0 {
            let q = pose.apply(&Point3::from(nalgebra::Vector3::from(a.points[i])));
            if let Some(px) = b.k.project(&q) {
                pts.push(a.points[i]);
                pix.push([px.x, px.y]);
            }
        }
    }
    let spread_ok = spread(&pix, b.width, b.height) >= t.min_spread;
    let depth_scale = 0.5 * (med_a + med_b);
    let baseline_ok = baseline > t.min_baseline_ratio * depth_scale;
    if !spread_ok || !baseline_ok || pts.len() <= t.gcr_min.max(6) {
        set(Flag::DegenerateGeometry);
    }
    out.recovery = recover(&pts, &pix, &pose, b, &a.key, &b.key, cfg)?;
    let rob = &out.recovery;
    let failed = !rob.robust_solved
        || !(rob.robust_rot_err_deg <= t.max_rot_err_deg)
        || (baseline_ok && !(rob.robust_trans_err_deg <= t.max_trans_err_deg));
    if failed && pts.len() > t.gcr_min.max(6) {
        set(Flag::FailedRecovery);
    }
    out.flags = flags;
    Ok(out)
}

/// Geometric mean of the standard deviations of u / width and v / height (0 for fewer than
/// 2): small for a patch, not for a strip along one image side (which constrains the pose).
fn spread(pix: &[[f64; 2]], w: usize, h: usize) -> f64 {
    if pix.len() < 2 {
        return 0.0;
    }
    let n = pix.len() as f64;
    let (mut su, mut sv) = (0.0, 0.0);
    for p in pix {
        su += p[0];
        sv += p[1];
    }
    let (mu, mv) = (su / n, sv / n);
    let (mut vu, mut vv) = (0.0, 0.0);
    for p in pix {
        vu += (p[0] - mu).powi(2);
        vv += (p[1] - mv).powi(2);
    }
    ((vu / n).sqrt() / w as f64 * (vv / n).sqrt() / h as f64).sqrt()
}

/// Check many pairs in parallel; results in input order (deterministic for any thread count).
pub fn check_pairs(
    pairs: &[(&GridView, &GridView, u32, Option<TableEntry>)],
    cfg: &QaConfig,
) -> Result<Vec<PairCheck>, QaError> {
    pairs.par_iter().map(|(a, b, bucket, t)| check_pair(a, b, *bucket, *t, cfg)).collect()
}

/// Fraction of `checks` carrying each flag, in [`Flag::ALL`] order.
pub fn flag_fractions(checks: &[PairCheck]) -> Vec<(Flag, f64)> {
    Flag::ALL
        .iter()
        .map(|&f| (f, ratio(checks.iter().filter(|c| c.has(f)).count(), checks.len())))
        .collect()
}

/// Gates exceeded by `checks`: (flag, observed fraction, allowed fraction).
pub fn gate_failures(checks: &[PairCheck], cfg: &QaConfig) -> Vec<(Flag, f64, f64)> {
    flag_fractions(checks)
        .into_iter()
        .filter(|(f, frac)| *frac > f.gate(&cfg.gates))
        .map(|(f, frac)| (f, frac, f.gate(&cfg.gates)))
        .collect()
}
