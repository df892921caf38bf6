//! Pose recovery from the ground-truth correspondences under the perturbation protocol.
//!
//! Protocol (all randomness from one ChaCha8 stream seeded with
//! `problem_seed(perturbation.seed, xxh3_64(view_a + "\n" + view_b))`, so each pair's result
//! is reproducible and independent of the order and thread count):
//! 1. the inputs are view a's grid points that pass the trainer's depth test in view b and
//!    their exact projections in view b (f64);
//! 2. every pixel gets Gaussian noise of `pixel_noise` px per axis;
//! 3. `round(outlier_fraction * n)` correspondences, chosen uniformly without replacement,
//!    get a pixel uniform in view b's image instead;
//! 4. the prior P_reg is the ground truth rotated by `prior_rot_deg` about a uniform random
//!    axis, with `prior_trans_frac * |t|` times a uniform random direction added to t;
//! 5. weights are uniform (1 / n);
//! 6. the weighted RANSAC runs in paper mode (algorithm 1) and in robust mode with the next
//!    two seeds of the stream; errors are `geloc_core::metrics` rotation and (signed)
//!    translation-direction errors of `cam2_from_cam1` against the ground truth.

use geloc_core::metrics::{rotation_error_deg, translation_error_deg, TranslationSign};
use geloc_core::{Cam2FromCam1, Intrinsics};
use geloc_corr3d2d::{problem_seed, solve, PnpInput, PnpOutcome, RansacConfig};
use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::QaConfig;
use crate::{GridView, QaError};

/// Results of both modes (NaN errors and `false` where not solved).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recovery {
    /// Correspondences used.
    pub n: u32,
    /// The pair's seed.
    pub seed: u64,
    /// Paper mode returned a pose.
    pub paper_solved: bool,
    /// Paper-mode rotation error, degrees.
    pub paper_rot_err_deg: f64,
    /// Paper-mode translation-direction error, degrees.
    pub paper_trans_err_deg: f64,
    /// Paper-mode inliers.
    pub paper_inliers: u32,
    /// Robust mode returned a pose.
    pub robust_solved: bool,
    /// Robust-mode rotation error, degrees.
    pub robust_rot_err_deg: f64,
    /// Robust-mode translation-direction error, degrees.
    pub robust_trans_err_deg: f64,
    /// Robust-mode inliers.
    pub robust_inliers: u32,
}

impl Recovery {
    /// Not attempted (no depth).
    pub fn skipped() -> Self {
        Self {
            n: 0,
            seed: 0,
            paper_solved: false,
            paper_rot_err_deg: f64::NAN,
            paper_trans_err_deg: f64::NAN,
            paper_inliers: 0,
            robust_solved: false,
            robust_rot_err_deg: f64::NAN,
            robust_trans_err_deg: f64::NAN,
            robust_inliers: 0,
        }
    }
}

/// The seed of pair (view_a, view_b) under base seed `base`.
pub fn pair_seed(base: u64, view_a: &str, view_b: &str) -> u64 {
    let key = format!("{view_a}\n{view_b}");
    problem_seed(base, xxhash_rust::xxh3::xxh3_64(key.as_bytes()))
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    // Box-Muller; u1 in (0, 1].
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
        let n = v.norm();
        if n > 1e-9 {
            return v / n;
        }
    }
}

fn errors(pred: &Cam2FromCam1, gt: &Cam2FromCam1) -> (f64, f64) {
    let r = rotation_error_deg(&pred.rotation(), &gt.rotation());
    let t = translation_error_deg(&pred.translation(), &gt.translation(), TranslationSign::Signed)
        .unwrap_or(f64::NAN);
    (r, t)
}

/// Recover `gt` from camera-1 `points` and their exact pixels in view `b` (see module docs).
pub fn recover(
    points: &[[f64; 3]],
    pixels: &[[f64; 2]],
    gt: &Cam2FromCam1,
    b: &GridView,
    view_a: &str,
    view_b: &str,
    cfg: &QaConfig,
) -> Result<Recovery, QaError> {
    let p = &cfg.perturbation;
    let seed = pair_seed(p.seed, view_a, view_b);
    let mut out = Recovery {
        n: u32::try_from(points.len()).unwrap_or(u32::MAX),
        seed,
        ..Recovery::skipped()
    };
    let n = points.len().min(pixels.len());
    if n == 0 {
        return Ok(out);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pix: Vec<[f64; 2]> = pixels[..n]
        .iter()
        .map(|q| {
            [q[0] + p.pixel_noise * gaussian(&mut rng), q[1] + p.pixel_noise * gaussian(&mut rng)]
        })
        .collect();
    let n_out = ((p.outlier_fraction * n as f64).round() as usize).min(n);
    let idx = rand::seq::index::sample(&mut rng, n, n_out);
    for i in idx.iter() {
        pix[i] =
            [rng.gen::<f64>() * b.width as f64 - 0.5, rng.gen::<f64>() * b.height as f64 - 0.5];
    }
    let axis = Unit::new_normalize(unit(&mut rng));
    let dr = Rotation3::from_axis_angle(&axis, p.prior_rot_deg.to_radians());
    let t = gt.translation();
    let prior_t = t + unit(&mut rng) * (p.prior_trans_frac * t.norm());
    let prior = Cam2FromCam1::from_rt(&(dr.matrix() * gt.rotation()), &prior_t)?;
    let weights = vec![1.0 / n as f64; n];
    let k: Intrinsics = b.k;
    let input =
        PnpInput { points: &points[..n], pixels: &pix, weights: &weights, k, prior: Some(prior) };
    let s_paper: u64 = rng.gen();
    let s_robust: u64 = rng.gen();
    if let PnpOutcome::Solved(s) = solve(&input, &RansacConfig::paper(), s_paper)? {
        let (r, t) = errors(&s.pose, gt);
        out.paper_solved = true;
        out.paper_rot_err_deg = r;
        out.paper_trans_err_deg = t;
        out.paper_inliers = u32::try_from(s.num_inliers).unwrap_or(u32::MAX);
    }
    if let PnpOutcome::Solved(s) = solve(&input, &RansacConfig::robust(), s_robust)? {
        let (r, t) = errors(&s.pose, gt);
        out.robust_solved = true;
        out.robust_rot_err_deg = r;
        out.robust_trans_err_deg = t;
        out.robust_inliers = u32::try_from(s.num_inliers).unwrap_or(u32::MAX);
    }
    Ok(out)
}
