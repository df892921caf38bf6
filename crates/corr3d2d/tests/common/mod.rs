//! Synthetic PnP problems for the integration tests (seeded, std + crate only).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use geloc_core::{Cam2FromCam1, Intrinsics};
use geloc_corr3d2d::ransac::sampler::SplitMix64;
use geloc_corr3d2d::Pose;
use nalgebra::{Rotation3, Vector3};

pub const W: f64 = 512.0;
pub const H: f64 = 384.0;

pub struct Synth {
    pub points: Vec<[f64; 3]>,
    pub pixels: Vec<[f64; 2]>,
    pub weights: Vec<f64>,
    pub is_outlier: Vec<bool>,
    pub k: Intrinsics,
    pub gt: Pose,
    pub prior: Cam2FromCam1,
}

pub fn gauss(rng: &mut SplitMix64) -> f64 {
    let u1 = rng.next_f64().max(1e-300);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

pub fn uni(rng: &mut SplitMix64, a: f64, b: f64) -> f64 {
    a + (b - a) * rng.next_f64()
}

pub fn random_rotation(rng: &mut SplitMix64, max_angle: f64) -> Rotation3<f64> {
    let axis = Vector3::new(gauss(rng), gauss(rng), gauss(rng)).normalize();
    Rotation3::from_scaled_axis(axis * uni(rng, 0.0, max_angle))
}

/// Scene kinds.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Scene {
    /// Random depths in [2, 12] m.
    General,
    /// A single tilted plane.
    Planar,
}

/// A problem with `n` candidate points (fewer survive the visibility test), pixel noise
/// `sigma`, a fraction `outliers` of random pixels, weights (informative: inliers ~7x).
pub fn synth(
    seed: u64,
    n: usize,
    sigma: f64,
    outliers: f64,
    informative: bool,
    scene: Scene,
) -> Synth {
    let mut rng = SplitMix64::new(seed);
    let f = uni(&mut rng, 300.0, 600.0);
    let k =
        Intrinsics::new(f, f, W / 2.0 - 0.5 + uni(&mut rng, -10.0, 10.0), H / 2.0 - 0.5).unwrap();
    let normal = Vector3::new(uni(&mut rng, -0.4, 0.4), uni(&mut rng, -0.4, 0.4), 1.0).normalize();
    let dist = uni(&mut rng, 4.0, 10.0);
    let r = random_rotation(&mut rng, 0.35);
    let c2 = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)).normalize()
        * uni(&mut rng, 0.5, 1.5);
    let gt = Pose { r: *r.matrix(), t: -(r * c2) };
    let mut points = Vec::new();
    let mut clean = Vec::new();
    for _ in 0..n {
        let (u, v) = (uni(&mut rng, 0.0, W), uni(&mut rng, 0.0, H));
        let ray = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let z = match scene {
            Scene::General => uni(&mut rng, 2.0, 12.0),
            Scene::Planar => dist / ray.dot(&normal),
        };
        let x = ray * z;
        let p2 = gt.apply(&x);
        if p2.z < 0.1 {
            continue;
        }
        let uv = [k.fx * p2.x / p2.z + k.cx, k.fy * p2.y / p2.z + k.cy];
        if uv[0] < 0.0 || uv[0] >= W || uv[1] < 0.0 || uv[1] >= H {
            continue;
        }
        points.push([x.x, x.y, x.z]);
        clean.push(uv);
    }
    let m = points.len();
    let n_out = (outliers * m as f64).round() as usize;
    // Outliers: a seeded choice of n_out indices (partial Fisher-Yates).
    let mut idx: Vec<usize> = (0..m).collect();
    for i in 0..n_out.min(m) {
        let j = i + rng.below(m - i);
        idx.swap(i, j);
    }
    let mut is_outlier = vec![false; m];
    idx.iter().take(n_out).for_each(|&i| is_outlier[i] = true);
    let mut pixels = Vec::with_capacity(m);
    for i in 0..m {
        if is_outlier[i] {
            pixels.push([uni(&mut rng, 0.0, W), uni(&mut rng, 0.0, H)]);
        } else {
            pixels.push([
                clean[i][0] + sigma * gauss(&mut rng),
                clean[i][1] + sigma * gauss(&mut rng),
            ]);
        }
    }
    let mut weights: Vec<f64> = (0..m)
        .map(|i| {
            if informative {
                (if is_outlier[i] { -1.0 } else { 1.0 } + gauss(&mut rng)).exp()
            } else {
                1.0
            }
        })
        .collect();
    let s: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= s);
    let dr = random_rotation(&mut rng, 5f64.to_radians());
    let pr = dr.matrix() * gt.r;
    let pt = gt.t + Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * 0.05;
    let prior = Cam2FromCam1::from_rt(&pr, &pt).unwrap();
    Synth { points, pixels, weights, is_outlier, k, gt, prior }
}

/// (rotation error in degrees, camera-centre error in metres).
pub fn errors(est: &Pose, gt: &Pose) -> (f64, f64) {
    (est.rotation_angle_to(gt).to_degrees(), (est.centre() - gt.centre()).norm())
}
