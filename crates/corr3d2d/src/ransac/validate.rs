//! Input and config validation for [`crate::ransac::solve`] (every check of issue item 7).

use crate::pnp::epnp::{principal_axes, COLLINEAR_RATIO};
use crate::ransac::{Mode, PnpInput, RansacConfig};
use crate::{Corr3d2dError, Pose};

fn bad(field: &'static str, value: impl ToString, reason: &'static str) -> Corr3d2dError {
    Corr3d2dError::InvalidConfig { field, value: value.to_string(), reason }
}

/// Check config and input; returns the prior as a [`Pose`].
pub(crate) fn validate(
    input: &PnpInput<'_>,
    cfg: &RansacConfig,
) -> Result<Option<Pose>, Corr3d2dError> {
    if cfg.max_iterations == 0 {
        return Err(bad("max_iterations", cfg.max_iterations, "must be >= 1"));
    }
    let min_k = match cfg.mode {
        Mode::Paper => 4,
        Mode::Robust => 3,
    };
    if cfg.sample_size < min_k || cfg.sample_size > 64 {
        return Err(bad(
            "sample_size",
            cfg.sample_size,
            "must be in [4, 64] (paper) or [3, 64] (robust)",
        ));
    }
    if !(cfg.threshold_px.is_finite() && cfg.threshold_px > 0.0) {
        return Err(bad("threshold_px", cfg.threshold_px, "must be finite and > 0"));
    }
    if !(cfg.beta.is_finite() && cfg.beta >= 0.0) {
        return Err(bad("beta", cfg.beta, "must be finite and >= 0"));
    }
    if !(cfg.tau.is_finite() && cfg.tau > 0.0) {
        return Err(bad("tau", cfg.tau, "must be finite and > 0"));
    }
    if !(cfg.confidence > 0.0 && cfg.confidence <= 1.0) {
        return Err(bad("confidence", cfg.confidence, "must be in (0, 1]"));
    }
    if !(cfg.weight_tolerance.is_finite() && cfg.weight_tolerance >= 0.0) {
        return Err(bad("weight_tolerance", cfg.weight_tolerance, "must be finite and >= 0"));
    }
    let n = input.points.len();
    for (what, got) in [("pixels", input.pixels.len()), ("weights", input.weights.len())] {
        if got != n {
            return Err(Corr3d2dError::LengthMismatch { what, expected: n, got });
        }
    }
    input.k.validate().map_err(|e| Corr3d2dError::InvalidIntrinsics(e.to_string()))?;
    if let Some(i) = input.points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Corr3d2dError::NonFinite { what: "points", index: i });
    }
    if let Some(i) = input.pixels.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Corr3d2dError::NonFinite { what: "pixels", index: i });
    }
    if let Some(i) = input.weights.iter().position(|w| !w.is_finite()) {
        return Err(Corr3d2dError::NonFinite { what: "weights", index: i });
    }
    if let Some(i) = input.weights.iter().position(|&w| w < 0.0) {
        return Err(Corr3d2dError::NegativeWeight { index: i, value: input.weights[i] });
    }
    let sum: f64 = input.weights.iter().sum();
    if n > 0 && (sum - 1.0).abs() > cfg.weight_tolerance {
        return Err(Corr3d2dError::WeightsNotNormalised { sum, tolerance: cfg.weight_tolerance });
    }
    let prior = match &input.prior {
        Some(p) => {
            let pose = Pose::from_cam2_from_cam1(p);
            if !pose.is_finite() {
                return Err(Corr3d2dError::InvalidPrior(
                    "non-finite rotation or translation".into(),
                ));
            }
            Some(pose)
        }
        None => None,
    };
    if n <= cfg.min_correspondences {
        return Ok(prior); // NotApplicable, decided by the caller.
    }
    let positive = input.weights.iter().filter(|&&w| w > 0.0).count();
    if positive < cfg.sample_size {
        return Err(Corr3d2dError::TooFewPoints {
            what: "correspondences with positive weight",
            got: positive,
            needed: cfg.sample_size,
        });
    }
    let Some((_, _, s)) = principal_axes(input.points) else {
        return Err(Corr3d2dError::DegeneratePoints("no points".into()));
    };
    if !(s[0] > 0.0) {
        return Err(Corr3d2dError::DegeneratePoints("all points coincide".into()));
    }
    if s[1] <= COLLINEAR_RATIO * s[0] {
        return Err(Corr3d2dError::DegeneratePoints(format!(
            "points are collinear (singular values {:.3e}, {:.3e}, {:.3e})",
            s[0], s[1], s[2]
        )));
    }
    Ok(prior)
}
