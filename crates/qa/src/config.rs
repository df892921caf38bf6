//! QA configuration: checker thresholds, the perturbation protocol of pose recovery, and the
//! gates that make `geloc check` exit 1. Read from TOML; every field has a documented default
//! (see `docs/QA.md`), so an empty file is the default configuration.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::QaError;

/// Per-pair thresholds that raise flags.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Thresholds {
    /// Relative depth tolerance of the depth test (`|z - d| <= rel_tol * d`). Default 0.05.
    pub rel_tol: f64,
    /// Grid cells whose four corner depths differ by more than this ratio are a depth edge
    /// and are not interpolated. Default 1.2.
    pub edge_ratio: f64,
    /// `low_overlap` when the fraction of valid points that land on the other view's grid
    /// (either direction) is below this. Default 0.05.
    pub min_overlap: f64,
    /// `inconsistent_depth` when the occlusion-aware depth-consistency ratio (consistent /
    /// (consistent + in front of the other view's surface), both directions) is below this.
    /// Default 0.9 (clean pairs of every demo dataset score 0.97-1.0).
    pub min_consistency: f64,
    /// `inconsistent_depth` when the median relative depth error of the consistent points is
    /// above this (pairs with overlap >= `min_overlap_for_median` only). Default 0.01 (real
    /// depth is noisy; exact synthetic depth gives ~3e-8, a principal point 10 px off 1e-2 to
    /// 2e-2 on the orbit rig).
    pub max_median_rel_err: f64,
    /// The median criterion applies when both overlaps (consistent / valid) are at least this:
    /// in lower-overlap pairs, points occluded by less than `rel_tol` dominate the consistent
    /// set (clean demo pairs with overlap <= 0.10 reach medians of 0.028). Default 0.2.
    pub min_overlap_for_median: f64,
    /// Fewer tested points than this in total make the consistency statistics void (no
    /// `inconsistent_depth` flag). Default 30.
    pub min_tested: usize,
    /// The GCR terms apply with more than this many valid correspondences. Default 50.
    pub gcr_min: usize,
    /// `degenerate_geometry` when the camera baseline is below this fraction of the median
    /// depth (translation direction undefined). Default 1e-3.
    pub min_baseline_ratio: f64,
    /// `degenerate_geometry` when the correspondences' pixel spread (geometric mean of the
    /// standard deviations of u / width and v / height) is below this. Default 0.05.
    pub min_spread: f64,
    /// `failed_recovery` when the robust-mode rotation error exceeds this (degrees). Default 2.
    pub max_rot_err_deg: f64,
    /// `failed_recovery` when the robust-mode translation error exceeds this (degrees;
    /// not applied to degenerate pairs). Default 10.
    pub max_trans_err_deg: f64,
    /// `depth_range` (metric datasets) when a view's median depth is below this (metres).
    /// Default 0.05.
    pub min_metric_depth: f64,
    /// `depth_range` (metric datasets) when a view's median depth is above this (metres).
    /// Default 500.
    pub max_metric_depth: f64,
    /// `bad_intrinsics` when the principal point lies outside the central fraction
    /// `[0.5 - c, 0.5 + c]` of the image in either axis. Default 0.25.
    pub max_principal_offset: f64,
    /// `table_mismatch` when a pair table's recorded overlap differs from the computed one by
    /// more than this. Default 0.1.
    pub max_table_overlap_diff: f64,
    /// Recorded overlaps are compared only when both delivered views show at least this
    /// fraction of their stored image (a bucket crop changes the overlaps). Default 0.95.
    pub min_table_coverage: f64,
    /// Recorded overlaps are compared only when both views' depth is dense on the stride-8
    /// grid: at least this fraction of their valid grid points have all their grid neighbours
    /// valid ([`crate::GridView::dense_fraction`]). Sparse depth (lidar) is not: the miner
    /// tests against the full-resolution depth and the trainer against the grid, which sample
    /// a sparse depth at different pixels. Default 0.5.
    pub min_dense_fraction: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            rel_tol: 0.05,
            edge_ratio: 1.2,
            min_overlap: 0.05,
            min_consistency: 0.9,
            max_median_rel_err: 0.01,
            min_overlap_for_median: 0.2,
            min_tested: 30,
            gcr_min: 50,
            min_baseline_ratio: 1e-3,
            min_spread: 0.05,
            max_rot_err_deg: 2.0,
            max_trans_err_deg: 10.0,
            min_metric_depth: 0.05,
            max_metric_depth: 500.0,
            max_principal_offset: 0.25,
            max_table_overlap_diff: 0.1,
            min_table_coverage: 0.95,
            min_dense_fraction: 0.5,
        }
    }
}

/// The perturbation protocol of pose recovery, applied to the ground-truth correspondences of
/// view a's grid in view b, seeded per pair (see [`crate::recover`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Perturbation {
    /// Gaussian pixel noise, standard deviation in pixels, per axis. Default 1.0.
    pub pixel_noise: f64,
    /// Fraction of correspondences replaced by a uniform random pixel. Default 0.2.
    pub outlier_fraction: f64,
    /// Prior (P_reg) rotation perturbation: angle in degrees about a random axis. Default 5.
    pub prior_rot_deg: f64,
    /// Prior translation perturbation: a random direction scaled by this fraction of
    /// `|t_gt|`. Default 0.1.
    pub prior_trans_frac: f64,
    /// Base seed; the pair seed is `problem_seed(seed, xxh3(view_a + "\n" + view_b))`.
    /// Default 0.
    pub seed: u64,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self {
            pixel_noise: 1.0,
            outlier_fraction: 0.2,
            prior_rot_deg: 5.0,
            prior_trans_frac: 0.1,
            seed: 0,
        }
    }
}

/// Gates: the largest allowed fraction of checked pairs carrying each flag; `geloc check`
/// exits 1 when any is exceeded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gates {
    /// `no_depth`. Default 1.0 (datasets without depth are legitimate).
    pub no_depth: f64,
    /// `low_overlap`. Default 0.2.
    pub low_overlap: f64,
    /// `inconsistent_depth`. Default 0.01.
    pub inconsistent_depth: f64,
    /// `degenerate_geometry`. Default 0.05.
    pub degenerate_geometry: f64,
    /// `failed_recovery`. Default 0.01.
    pub failed_recovery: f64,
    /// `depth_range`. Default 0.
    pub depth_range: f64,
    /// `bad_intrinsics`. Default 0.
    pub bad_intrinsics: f64,
    /// `table_mismatch`. Default 0.
    pub table_mismatch: f64,
}

impl Default for Gates {
    fn default() -> Self {
        Self {
            no_depth: 1.0,
            low_overlap: 0.2,
            inconsistent_depth: 0.01,
            degenerate_geometry: 0.05,
            failed_recovery: 0.01,
            depth_range: 0.0,
            bad_intrinsics: 0.0,
            table_mismatch: 0.0,
        }
    }
}

/// The whole QA configuration (`[thresholds]`, `[perturbation]`, `[gates]`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QaConfig {
    /// Flag thresholds.
    pub thresholds: Thresholds,
    /// Pose-recovery perturbation protocol.
    pub perturbation: Perturbation,
    /// Exit gates.
    pub gates: Gates,
}

impl QaConfig {
    /// The configuration for exact (synthetic or rendered) depth: `max_median_rel_err = 1e-4`
    /// instead of 0.01. Exact depth gives median relative errors near 3e-8; a principal point
    /// 0.5 px off gives 6e-4 to 1.2e-3 (measured on the synthetic orbit rig, docs/QA.md).
    pub fn exact_depth() -> Self {
        let mut c = Self::default();
        c.thresholds.max_median_rel_err = 1e-4;
        c
    }

    /// Parse TOML text (`what` names the source in errors) and validate it.
    pub fn from_toml(text: &str, what: &str) -> Result<Self, QaError> {
        let cfg: QaConfig = toml::from_str(text)
            .map_err(|e| QaError::Config { what: what.into(), detail: e.to_string() })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Read and validate a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, QaError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| QaError::Io { path: path.into(), source })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Reject non-finite or out-of-range values.
    pub fn validate(&self) -> Result<(), QaError> {
        let t = &self.thresholds;
        let p = &self.perturbation;
        let g = &self.gates;
        let checks: [(&str, f64, f64, f64); 25] = [
            ("thresholds.rel_tol", t.rel_tol, 0.0, 1.0),
            ("thresholds.edge_ratio", t.edge_ratio, 1.0, f64::MAX),
            ("thresholds.min_overlap", t.min_overlap, 0.0, 1.0),
            ("thresholds.min_consistency", t.min_consistency, 0.0, 1.0),
            ("thresholds.max_median_rel_err", t.max_median_rel_err, 0.0, f64::MAX),
            ("thresholds.min_overlap_for_median", t.min_overlap_for_median, 0.0, 1.0),
            ("thresholds.min_baseline_ratio", t.min_baseline_ratio, 0.0, f64::MAX),
            ("thresholds.min_spread", t.min_spread, 0.0, 1.0),
            ("thresholds.max_rot_err_deg", t.max_rot_err_deg, 0.0, 180.0),
            ("thresholds.max_trans_err_deg", t.max_trans_err_deg, 0.0, 180.0),
            ("thresholds.min_metric_depth", t.min_metric_depth, 0.0, f64::MAX),
            ("thresholds.max_metric_depth", t.max_metric_depth, 0.0, f64::MAX),
            ("thresholds.max_principal_offset", t.max_principal_offset, 0.0, 0.5),
            ("thresholds.max_table_overlap_diff", t.max_table_overlap_diff, 0.0, 1.0),
            ("thresholds.min_table_coverage", t.min_table_coverage, 0.0, 1.0),
            ("thresholds.min_dense_fraction", t.min_dense_fraction, 0.0, 1.0),
            ("perturbation.pixel_noise", p.pixel_noise, 0.0, 1e4),
            ("perturbation.outlier_fraction", p.outlier_fraction, 0.0, 0.95),
            ("perturbation.prior_rot_deg", p.prior_rot_deg, 0.0, 180.0),
            ("perturbation.prior_trans_frac", p.prior_trans_frac, 0.0, 1e3),
            ("gates.low_overlap", g.low_overlap, 0.0, 1.0),
            ("gates.inconsistent_depth", g.inconsistent_depth, 0.0, 1.0),
            ("gates.degenerate_geometry", g.degenerate_geometry, 0.0, 1.0),
            ("gates.failed_recovery", g.failed_recovery, 0.0, 1.0),
            ("gates.depth_range", g.depth_range, 0.0, 1.0),
        ];
        for (what, v, lo, hi) in checks {
            if !(v >= lo && v <= hi) {
                return Err(QaError::Config {
                    what: what.into(),
                    detail: format!("{v} is outside [{lo}, {hi}]"),
                });
            }
        }
        for (what, v) in [
            ("gates.no_depth", g.no_depth),
            ("gates.bad_intrinsics", g.bad_intrinsics),
            ("gates.table_mismatch", g.table_mismatch),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(QaError::Config {
                    what: what.into(),
                    detail: format!("{v} not in [0, 1]"),
                });
            }
        }
        Ok(())
    }
}
