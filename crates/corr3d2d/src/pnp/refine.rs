//! Levenberg-Marquardt refinement of the reprojection error over SE(3), f64.
//!
//! Update `T <- exp(xi) T` with `xi = (omega, v)`: `R' = exp(omega) R`, `t' = exp(omega) t + v`.
//! Residuals are pixel differences; robust losses are applied by iteratively reweighted least
//! squares, and a step is accepted only if the robust cost decreases (classic LM damping on
//! the diagonal). Points behind camera 2 contribute a constant ([`Loss::behind_cost`]) and no
//! gradient.

use geloc_core::Intrinsics;
use nalgebra::{Matrix6, Rotation3, Vector3, Vector6};

use crate::pose::Pose;

/// Robust loss on the squared pixel error `s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss {
    /// `rho(s) = s`.
    Squared,
    /// `rho(s) = min(s, threshold^2)` (MSAC): points beyond the threshold are ignored.
    Truncated {
        /// Threshold, pixels.
        threshold: f64,
    },
    /// `rho(s) = c^2 ln(1 + s / c^2)`.
    Cauchy {
        /// Scale c, pixels.
        scale: f64,
    },
}

impl Loss {
    /// Loss value of a squared error.
    #[inline]
    pub fn rho(&self, s: f64) -> f64 {
        match *self {
            Loss::Squared => s,
            Loss::Truncated { threshold } => s.min(threshold * threshold),
            Loss::Cauchy { scale } => {
                let c2 = scale * scale;
                c2 * (s / c2).ln_1p()
            }
        }
    }
    /// IRLS weight `rho'(s)`.
    #[inline]
    pub fn weight(&self, s: f64) -> f64 {
        match *self {
            Loss::Squared => 1.0,
            Loss::Truncated { threshold } => {
                if s < threshold * threshold {
                    1.0
                } else {
                    0.0
                }
            }
            Loss::Cauchy { scale } => 1.0 / (1.0 + s / (scale * scale)),
        }
    }
    /// Cost of a point behind the camera (infinite for the squared loss: such a pose is
    /// rejected outright).
    pub fn behind_cost(&self) -> f64 {
        match *self {
            Loss::Squared => f64::INFINITY,
            Loss::Truncated { threshold } => threshold * threshold,
            Loss::Cauchy { .. } => self.rho(1e12),
        }
    }
}

/// LM settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineConfig {
    /// Maximum LM iterations (accepted or rejected steps). Default 25.
    pub max_iterations: usize,
    /// Loss. Default [`Loss::Squared`].
    pub loss: Loss,
    /// Stop when the step norm falls below this. Default 1e-10.
    pub step_tol: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction. Default 1e-10.
    pub rel_tol: f64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        Self { max_iterations: 25, loss: Loss::Squared, step_tol: 1e-10, rel_tol: 1e-10 }
    }
}

/// Robust cost of `pose` over the correspondences selected by `idx` (all when `None`).
pub fn cost(
    pose: &Pose,
    k: &Intrinsics,
    points: &[[f64; 3]],
    pixels: &[[f64; 2]],
    idx: Option<&[usize]>,
    loss: Loss,
) -> f64 {
    let mut c = 0.0;
    let mut add = |i: usize| {
        let (Some(x), Some(uv)) = (points.get(i), pixels.get(i)) else { return };
        c += match crate::pose::reproj_err2(pose, k, &Vector3::from(*x), uv) {
            Some(s) => loss.rho(s),
            None => loss.behind_cost(),
        };
    };
    match idx {
        Some(ids) => ids.iter().for_each(|&i| add(i)),
        None => (0..points.len().min(pixels.len())).for_each(&mut add),
    }
    c
}

/// Refine `init` over the selected correspondences. Returns the refined pose and its cost;
/// never worse than `init` (returns `init` when no step improves).
pub fn refine(
    init: &Pose,
    k: &Intrinsics,
    points: &[[f64; 3]],
    pixels: &[[f64; 2]],
    idx: Option<&[usize]>,
    cfg: &RefineConfig,
) -> (Pose, f64) {
    let loss = cfg.loss;
    let mut pose = *init;
    let (mut cur, mut jtj, mut jtr) = linearize(&pose, k, points, pixels, idx, loss);
    if !cur.is_finite() {
        return (pose, cur);
    }
    let mut lambda = 1e-4;
    for _ in 0..cfg.max_iterations {
        let mut a = jtj;
        for d in 0..6 {
            a[(d, d)] += lambda * jtj[(d, d)].max(1e-12);
        }
        let Some(chol) = a.cholesky() else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
            continue;
        };
        let step = -chol.solve(&jtr);
        if !step.iter().all(|v| v.is_finite()) {
            break;
        }
        let cand = apply_step(&pose, &step);
        // Cost and linearisation of the candidate in one pass (steps are rarely rejected).
        let (c, cj, cr) = linearize(&cand, k, points, pixels, idx, loss);
        if c < cur {
            let rel = (cur - c) / cur.max(1e-300);
            (pose, cur, jtj, jtr) = (cand, c, cj, cr);
            lambda = (lambda * 0.1).max(1e-12);
            if step.norm() < cfg.step_tol || rel < cfg.rel_tol {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 || step.norm() < cfg.step_tol {
                break;
            }
        }
    }
    (pose, cur)
}

/// `exp(xi) T` for `xi = (omega, v)`.
fn apply_step(p: &Pose, xi: &Vector6<f64>) -> Pose {
    let dr = *Rotation3::new(Vector3::new(xi[0], xi[1], xi[2])).matrix();
    Pose { r: dr * p.r, t: dr * p.t + Vector3::new(xi[3], xi[4], xi[5]) }
}

/// Robust cost, `J^T W J` and `J^T W r` at `pose` (left perturbation), in one pass.
fn linearize(
    pose: &Pose,
    k: &Intrinsics,
    points: &[[f64; 3]],
    pixels: &[[f64; 2]],
    idx: Option<&[usize]>,
    loss: Loss,
) -> (f64, Matrix6<f64>, Vector6<f64>) {
    let mut cost = 0.0;
    let mut jtj = Matrix6::zeros();
    let mut jtr = Vector6::zeros();
    let mut add = |i: usize| {
        let (Some(x), Some(uv)) = (points.get(i), pixels.get(i)) else { return };
        let p = pose.apply(&Vector3::from(*x));
        if !(p.z > 0.0) {
            cost += loss.behind_cost();
            return;
        }
        let iz = 1.0 / p.z;
        let (xn, yn) = (p.x * iz, p.y * iz);
        let ru = k.fx * xn + k.cx - uv[0];
        let rv = k.fy * yn + k.cy - uv[1];
        let s2 = ru * ru + rv * rv;
        cost += if s2.is_finite() { loss.rho(s2) } else { loss.behind_cost() };
        let w = loss.weight(s2);
        if w == 0.0 || !w.is_finite() {
            return;
        }
        // d(pixel)/dP, then dP/dxi = [-[P]x | I].
        let du = Vector3::new(k.fx * iz, 0.0, -k.fx * xn * iz);
        let dv = Vector3::new(0.0, k.fy * iz, -k.fy * yn * iz);
        let ju = Vector6::new(
            p.y * du.z - p.z * du.y,
            p.z * du.x - p.x * du.z,
            p.x * du.y - p.y * du.x,
            du.x,
            du.y,
            du.z,
        );
        let jv = Vector6::new(
            p.y * dv.z - p.z * dv.y,
            p.z * dv.x - p.x * dv.z,
            p.x * dv.y - p.y * dv.x,
            dv.x,
            dv.y,
            dv.z,
        );
        jtj += (ju * ju.transpose() + jv * jv.transpose()) * w;
        jtr += (ju * ru + jv * rv) * w;
    };
    match idx {
        Some(ids) => ids.iter().for_each(|&i| add(i)),
        None => (0..points.len().min(pixels.len())).for_each(&mut add),
    }
    (cost, jtj, jtr)
}
