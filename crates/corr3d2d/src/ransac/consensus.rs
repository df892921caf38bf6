//! Consensus: how a hypothesis is scored against all correspondences.
//!
//! A correspondence is an inlier when its point is in front of camera 2 (z > 0) and its
//! reprojection error is below the threshold (strict `<`, compared squared). The paper score is
//! `N_inliers + beta * exp(-||[R|t] - P_reg||_F / tau)` (prior term 0 without a prior); the
//! MSAC cost is `sum min(e^2, thr^2)` (a point behind the camera costs `thr^2`).
//!
//! The correspondences are copied once into structure-of-arrays form so the scoring loop
//! vectorises, and the inlier test is division-free (`a^2 + b^2 < thr^2 z^2` with the error
//! `(a / z, b / z)`); every score, count and mask uses that one kernel, so they agree exactly
//! on borderline points.

use crate::pose::Pose;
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
#[derive(Debug, Clone)]
pub struct Consensus {
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    us: Vec<f64>,
    vs: Vec<f64>,
    ws: Vec<f64>,
    k: [f64; 4],
    thr2: f64,
    prior: Option<Pose>,
    beta: f64,
    tau: f64,
}

/// Points per block between bail-out checks.
const BLOCK: usize = 64;

impl Consensus {
    /// Threshold in pixels; `beta`, `tau` and `prior` define the paper's prior term.
    pub fn new(
        data: Data<'_>,
        weights: &[f64],
        threshold: f64,
        prior: Option<Pose>,
        beta: f64,
        tau: f64,
    ) -> Self {
        let n = data.points.len().min(data.pixels.len());
        let col = |f: &dyn Fn(usize) -> f64| (0..n).map(f).collect::<Vec<f64>>();
        Self {
            xs: col(&|i| data.points[i][0]),
            ys: col(&|i| data.points[i][1]),
            zs: col(&|i| data.points[i][2]),
            us: col(&|i| data.pixels[i][0]),
            vs: col(&|i| data.pixels[i][1]),
            ws: col(&|i| weights.get(i).copied().unwrap_or(0.0)),
            k: [data.k.fx, data.k.fy, data.k.cx, data.k.cy],
            thr2: threshold * threshold,
            prior,
            beta,
            tau,
        }
    }

    /// Per point of `start..start + out.len()`: the numerators `(a, b)` of the pixel error and
    /// the depth `z`, with `error = (a / z, b / z)`. The inlier test is division-free:
    /// `z > 0 && a^2 + b^2 < thr^2 z^2` (this one definition is used by every count, score
    /// and mask).
    #[inline]
    fn residuals(&self, pose: &Pose, start: usize, out: &mut [[f64; 3]]) {
        let r = &pose.r;
        let (t0, t1, t2) = (pose.t[0], pose.t[1], pose.t[2]);
        let [fx, fy, cx, cy] = self.k;
        let end = start + out.len();
        let (xs, ys, zs) = (&self.xs[start..end], &self.ys[start..end], &self.zs[start..end]);
        let (us, vs) = (&self.us[start..end], &self.vs[start..end]);
        for i in 0..out.len() {
            let (x, y, z) = (xs[i], ys[i], zs[i]);
            let px = r[(0, 0)] * x + r[(0, 1)] * y + r[(0, 2)] * z + t0;
            let py = r[(1, 0)] * x + r[(1, 1)] * y + r[(1, 2)] * z + t1;
            let pz = r[(2, 0)] * x + r[(2, 1)] * y + r[(2, 2)] * z + t2;
            out[i] = [fx * px + (cx - us[i]) * pz, fy * py + (cy - vs[i]) * pz, pz];
        }
    }

    #[inline]
    fn is_inlier(&self, q: &[f64; 3]) -> bool {
        q[2] > 0.0 && q[0] * q[0] + q[1] * q[1] < self.thr2 * q[2] * q[2]
    }

    /// Inlier count, MSAC cost and inlier weight mass of `pose`.
    pub fn support(&self, pose: &Pose) -> Support {
        self.support_at_least(pose, 0).unwrap_or(Support {
            num_inliers: 0,
            msac: f64::INFINITY,
            inlier_weight: 0.0,
        })
    }

    /// As [`Consensus::support`], but `None` once the hypothesis provably cannot reach
    /// `min_inliers` inliers (inliers so far + points left < `min_inliers`, checked every 64
    /// points). Exact: a `Some` result equals [`Consensus::support`].
    pub fn support_at_least(&self, pose: &Pose, min_inliers: usize) -> Option<Support> {
        let n = self.xs.len();
        let mut s = Support { num_inliers: 0, msac: 0.0, inlier_weight: 0.0 };
        let mut buf = [[0.0; 3]; BLOCK];
        let mut start = 0;
        while start < n {
            let len = BLOCK.min(n - start);
            self.residuals(pose, start, &mut buf[..len]);
            for (q, w) in buf[..len].iter().zip(&self.ws[start..start + len]) {
                if self.is_inlier(q) {
                    s.num_inliers += 1;
                    s.msac += (q[0] * q[0] + q[1] * q[1]) / (q[2] * q[2]);
                    s.inlier_weight += *w;
                } else {
                    s.msac += self.thr2;
                }
            }
            start += len;
            if s.num_inliers + (n - start) < min_inliers {
                return None;
            }
        }
        Some(s)
    }

    /// Inlier count of `pose`, or `None` once it provably cannot reach `min_inliers` (checked
    /// every 64 points; exact). No division: the paper loop's hot path.
    pub fn count_at_least(&self, pose: &Pose, min_inliers: usize) -> Option<usize> {
        let n = self.xs.len();
        let mut count = 0;
        let mut buf = [[0.0; 3]; BLOCK];
        let mut start = 0;
        while start < n {
            let len = BLOCK.min(n - start);
            self.residuals(pose, start, &mut buf[..len]);
            count += buf[..len].iter().filter(|q| self.is_inlier(q)).count();
            start += len;
            if count + (n - start) < min_inliers {
                return None;
            }
        }
        Some(count)
    }

    /// Inlier count only.
    pub fn count_inliers(&self, pose: &Pose) -> usize {
        self.count_at_least(pose, 0).unwrap_or(0)
    }

    /// The inlier mask of `pose`.
    pub fn inlier_mask(&self, pose: &Pose) -> Vec<bool> {
        let n = self.xs.len();
        let mut mask = Vec::with_capacity(n);
        let mut buf = [[0.0; 3]; BLOCK];
        let mut start = 0;
        while start < n {
            let len = BLOCK.min(n - start);
            self.residuals(pose, start, &mut buf[..len]);
            mask.extend(buf[..len].iter().map(|q| self.is_inlier(q)));
            start += len;
        }
        mask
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
