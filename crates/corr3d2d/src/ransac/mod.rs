//! Weighted RANSAC PnP with an Estimator / Sampler / Consensus split.
//!
//! Two modes share inputs ([`PnpInput`]) and outputs ([`PnpOutcome`]):
//!
//! * [`Mode::Paper`]: GeLoc3R algorithm 1 exactly (see [`paper`]).
//! * [`Mode::Robust`] (default): the changes the anchors (`ransac-anchors.md`) show are needed
//!   (see [`robust`] for every difference and why).
//!
//! Validation ([`validate`]) turns every bad input into a typed [`Corr3d2dError`]: mismatched
//! lengths, NaN/inf anywhere, negative weights, weights not summing to 1, fewer positive-weight
//! points than a sample, coincident or collinear points, a non-finite prior, bad intrinsics or
//! config. Too few correspondences (`n <= min_correspondences`, 50 by default as in the paper)
//! is not an error but [`PnpOutcome::NotApplicable`]. Nothing here panics on input data.

pub mod consensus;
pub mod estimator;
pub mod paper;
pub mod robust;
pub mod sampler;
mod validate;

use geloc_core::{Cam2FromCam1, Intrinsics};

use crate::{Corr3d2dError, Pose};

/// Which algorithm to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// GeLoc3R algorithm 1, literally.
    Paper,
    /// P3P + local optimisation + guarded refit (default).
    #[default]
    Robust,
}

/// RANSAC parameters. `Default` is [`RansacConfig::robust`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacConfig {
    /// Algorithm.
    pub mode: Mode,
    /// Maximum iterations (samples). Paper: 50. Robust: 50.
    pub max_iterations: usize,
    /// Robust mode only: never stop before this many iterations. Default 5.
    pub min_iterations: usize,
    /// Robust mode only: stop once a clean sample was drawn with this probability (computed from
    /// the inlier weight mass of the best hypothesis for weighted sampling, the inlier ratio
    /// for PROSAC); `1.0` disables early stopping. Default 0.9999. Paper mode never stops early.
    pub confidence: f64,
    /// Correspondences per sample. Paper: 6 (EPnP, >= 4). Robust: 3 (P3P); >= 4 uses the
    /// planar-safe solver.
    pub sample_size: usize,
    /// Inlier threshold on the reprojection error, pixels. Default 2.
    pub threshold_px: f64,
    /// Prior-term weight beta. Default 0.5.
    pub beta: f64,
    /// Prior-term scale tau. Default 10.
    pub tau: f64,
    /// `NotApplicable` when there are this many valid correspondences or fewer. Default 50.
    pub min_correspondences: usize,
    /// Allowed |sum(w) - 1|. Default 1e-6.
    pub weight_tolerance: f64,
    /// Robust mode: PROSAC over the weight ranking instead of sampling proportionally to w.
    /// Default false.
    pub prosac: bool,
    /// Robust mode: LM local optimisation (truncated loss, all points) whenever the best
    /// hypothesis improves. Default true.
    pub local_optimisation: bool,
    /// Robust mode: final LM refit on the inliers, kept only if it does not lose inliers.
    /// Default true.
    pub final_refit: bool,
    /// Robust mode: when the loop ends without reaching `confidence`, also refine the prior
    /// with a graduated (coarse-to-fine threshold) LO and score it as a hypothesis.
    /// Default true.
    pub prior_hypothesis: bool,
}

impl RansacConfig {
    /// Algorithm 1 of the paper.
    pub fn paper() -> Self {
        Self {
            mode: Mode::Paper,
            max_iterations: 50,
            min_iterations: 50,
            confidence: 1.0,
            sample_size: 6,
            threshold_px: 2.0,
            beta: 0.5,
            tau: 10.0,
            min_correspondences: 50,
            weight_tolerance: 1e-6,
            prosac: false,
            local_optimisation: false,
            final_refit: false,
            prior_hypothesis: false,
        }
    }

    /// The robust default.
    pub fn robust() -> Self {
        Self {
            mode: Mode::Robust,
            min_iterations: 5,
            confidence: 0.9999,
            sample_size: 3,
            local_optimisation: true,
            final_refit: true,
            prior_hypothesis: true,
            ..Self::paper()
        }
    }
}

impl Default for RansacConfig {
    fn default() -> Self {
        Self::robust()
    }
}

/// One PnP problem: camera-1 points, their observed pixels in camera 2, weights and a prior.
#[derive(Debug, Clone, Copy)]
pub struct PnpInput<'a> {
    /// Camera-1 points (metres).
    pub points: &'a [[f64; 3]],
    /// Observed pixels in camera 2.
    pub pixels: &'a [[f64; 2]],
    /// Weights, non-negative, summing to 1.
    pub weights: &'a [f64],
    /// Intrinsics of camera 2.
    pub k: Intrinsics,
    /// The prior pose P_reg (e.g. the regressed pose); `None` drops the prior term.
    pub prior: Option<Cam2FromCam1>,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// All `max_iterations` were run.
    MaxIterations,
    /// The confidence criterion was met (robust mode).
    Confident,
}

impl StopReason {
    /// Short name for CSV output.
    pub fn as_str(&self) -> &'static str {
        match self {
            StopReason::MaxIterations => "max_iterations",
            StopReason::Confident => "confident",
        }
    }
}

/// A solved problem.
#[derive(Debug, Clone, PartialEq)]
pub struct PnpSolution {
    /// The estimated pose (camera-1 points into camera 2).
    pub pose: Cam2FromCam1,
    /// Inlier mask of `pose` (same order as the input).
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub num_inliers: usize,
    /// Paper score of `pose`: `N_inliers + beta exp(-||[R|t] - P_reg||_F / tau)`.
    pub score: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Why the loop ended.
    pub stop: StopReason,
}

/// Why no pose is returned (not an error: the input is valid but PnP does not apply).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NotApplicable {
    /// `n <= min_correspondences`.
    TooFewCorrespondences {
        /// Correspondences given.
        n: usize,
        /// The configured minimum (exclusive).
        min: usize,
    },
    /// No iteration produced a finite hypothesis.
    NoHypothesis,
}

impl NotApplicable {
    /// Short name for CSV output.
    pub fn as_str(&self) -> &'static str {
        match self {
            NotApplicable::TooFewCorrespondences { .. } => "not_applicable_too_few",
            NotApplicable::NoHypothesis => "not_applicable_no_hypothesis",
        }
    }
}

/// Result of [`solve`].
#[derive(Debug, Clone, PartialEq)]
pub enum PnpOutcome {
    /// A pose was found.
    Solved(PnpSolution),
    /// PnP does not apply to this input.
    NotApplicable(NotApplicable),
}

/// Solve one problem with `cfg`, all randomness from `seed` (bit-reproducible).
pub fn solve(
    input: &PnpInput<'_>,
    cfg: &RansacConfig,
    seed: u64,
) -> Result<PnpOutcome, Corr3d2dError> {
    let prior = validate::validate(input, cfg)?;
    if input.points.len() <= cfg.min_correspondences {
        return Ok(PnpOutcome::NotApplicable(NotApplicable::TooFewCorrespondences {
            n: input.points.len(),
            min: cfg.min_correspondences,
        }));
    }
    let found = match cfg.mode {
        Mode::Paper => paper::run(input, cfg, prior, seed),
        Mode::Robust => robust::run(input, cfg, prior, seed),
    };
    let Some(found) = found else {
        return Ok(PnpOutcome::NotApplicable(NotApplicable::NoHypothesis));
    };
    let data = estimator::Data { k: &input.k, points: input.points, pixels: input.pixels };
    let cons =
        consensus::Consensus::new(data, input.weights, cfg.threshold_px, prior, cfg.beta, cfg.tau);
    let inliers = cons.inlier_mask(&found.pose);
    let num_inliers = inliers.iter().filter(|&&b| b).count();
    Ok(PnpOutcome::Solved(PnpSolution {
        pose: found.pose.to_cam2_from_cam1()?,
        score: cons.paper_score(&found.pose, num_inliers),
        inliers,
        num_inliers,
        iterations: found.iterations,
        stop: found.stop,
    }))
}

/// What a mode's loop returns to [`solve`].
#[derive(Debug, Clone, Copy)]
pub struct Found {
    /// The selected pose.
    pub pose: Pose,
    /// Iterations run.
    pub iterations: usize,
    /// Why the loop ended.
    pub stop: StopReason,
}
