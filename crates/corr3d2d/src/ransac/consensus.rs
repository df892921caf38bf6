//! Consensus: how a hypothesis is scored against all correspondences.
//!
//! A correspondence is an inlier when its point is in front of camera 2 (z > 0) and its
//! reprojection error is below the threshold (strict `<`, compared squared). The paper score is
//! `N_inliers + beta * exp(-||[R|t] - P_reg||_F / tau)` (prior term 0 without a prior); the
//! MSAC cost is `sum min(e^2, thr^2)` (a point behind the camera costs `thr^2`).

use nalgebra::Vector3;

use crate::pose::{reproj_err2, Pose};
use crate::ransac::estimator::Data;

/// Inlier count and MSAC cost of one hypothesis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support {
    /// Number of inliers.
    pub num_inliers: usize,
    /// MSAC cost (lower is better).
    pub msac: f64,
    /// Sum of the weights of the inliers.
    pub inlier_weight: f64,
}

/// Scores hypotheses.
#[derive(Debug, Clone, Copy)]
pub struct Consensus<'a> {
    data: Data<'a>,
    weights: &'a [f64],
    thr2: f64,
    prior: Option<Pose>,
    beta: f64,
    tau: f64,
}

impl<'a> Consensus<'a> {
    /// Threshold in pixels; `beta`, `tau` and `prior` define the paper's prior term.
    pub fn new(
        data: Data<'a>,
        weights: &'a [f64],
        threshold: f64,
        prior: Option<Pose>,
        beta: f64,
        tau: f64,
    ) -> Self {
        Self { data, weights, thr2: threshold * threshold, prior, beta, tau }
    }

    /// Inlier count, MSAC cost and inlier weight mass of `pose`.
    pub fn support(&self, pose: &Pose) -> Support {
        let mut s = Support { num_inliers: 0, msac: 0.0, inlier_weight: 0.0 };
        for (i, (x, uv)) in self.data.points.iter().zip(self.data.pixels).enumerate() {
            match reproj_err2(pose, self.data.k, &Vector3::from(*x), uv) {
                Some(e) if e < self.thr2 => {
                    s.num_inliers += 1;
                    s.msac += e;
                    s.inlier_weight += self.weights.get(i).copied().unwrap_or(0.0);
                }
                _ => s.msac += self.thr2,
            }
        }
        s
    }

    /// Inlier count only (the paper's loop).
    pub fn count_inliers(&self, pose: &Pose) -> usize {
        self.data
            .points
            .iter()
            .zip(self.data.pixels)
            .filter(|(x, uv)| {
                reproj_err2(pose, self.data.k, &Vector3::from(**x), uv)
                    .is_some_and(|e| e < self.thr2)
            })
            .count()
    }

    /// The inlier mask of `pose`.
    pub fn inlier_mask(&self, pose: &Pose) -> Vec<bool> {
        self.data
            .points
            .iter()
            .zip(self.data.pixels)
            .map(|(x, uv)| {
                reproj_err2(pose, self.data.k, &Vector3::from(*x), uv)
                    .is_some_and(|e| e < self.thr2)
            })
            .collect()
    }

    /// The prior term `beta * exp(-||[R|t] - P_reg||_F / tau)` (0 without a prior).
    pub fn prior_term(&self, pose: &Pose) -> f64 {
        match &self.prior {
            Some(p) => self.beta * (-pose.frobenius_distance(p) / self.tau).exp(),
            None => 0.0,
        }
    }

    /// The paper score `N_inliers + prior term`.
    pub fn paper_score(&self, pose: &Pose, num_inliers: usize) -> f64 {
        num_inliers as f64 + self.prior_term(pose)
    }
}
