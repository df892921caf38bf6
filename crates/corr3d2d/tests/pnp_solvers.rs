//! PnP solvers on synthetic data: exact recovery, noise bounds, planar scenes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{errors, synth, Scene};
use geloc_corr3d2d::pnp::epnp::epnp;
use geloc_corr3d2d::pnp::planar_safe::planar_safe_pnp;
use geloc_corr3d2d::pnp::refine::{refine, Loss, RefineConfig};
use geloc_corr3d2d::Pose;
use nalgebra::{Rotation3, Vector3};

#[test]
fn epnp_exact_at_zero_noise_general_and_planar() {
    for scene in [Scene::General, Scene::Planar] {
        for seed in 0..20 {
            let s = synth(seed, 200, 0.0, 0.0, false, scene);
            for n in [6usize, 20, s.points.len()] {
                let p = epnp(&s.k, &s.points[..n], &s.pixels[..n]).unwrap();
                let (re, ce) = errors(&p, &s.gt);
                assert!(re < 1e-6 && ce < 1e-6, "{scene:?} seed {seed} n {n}: {re} deg {ce} m");
            }
        }
    }
}

#[test]
fn planar_safe_exact_at_zero_noise_general_and_planar() {
    for scene in [Scene::General, Scene::Planar] {
        for seed in 0..20 {
            let s = synth(100 + seed, 200, 0.0, 0.0, false, scene);
            for n in [4usize, 6, s.points.len()] {
                let p = planar_safe_pnp(&s.k, &s.points[..n], &s.pixels[..n]).unwrap();
                let (re, ce) = errors(&p, &s.gt);
                assert!(re < 1e-6 && ce < 1e-6, "{scene:?} seed {seed} n {n}: {re} deg {ce} m");
            }
        }
    }
}

#[test]
fn error_bounds_at_half_pixel_noise() {
    for scene in [Scene::General, Scene::Planar] {
        for seed in 0..8 {
            let s = synth(200 + seed, 1000, 0.5, 0.0, false, scene);
            let p = planar_safe_pnp(&s.k, &s.points, &s.pixels).unwrap();
            let (re, ce) = errors(&p, &s.gt);
            assert!(re < 0.1 && ce < 0.05, "planar-safe {scene:?} seed {seed}: {re} deg {ce} m");
            let e = epnp(&s.k, &s.points, &s.pixels).unwrap();
            let (re, ce) = errors(&e, &s.gt);
            assert!(re < 0.5 && ce < 0.1, "epnp {scene:?} seed {seed}: {re} deg {ce} m");
        }
    }
}

#[test]
fn lm_converges_from_a_perturbed_pose_and_never_worsens() {
    let s = synth(7, 500, 0.0, 0.0, false, Scene::General);
    let dr = Rotation3::from_scaled_axis(Vector3::new(0.02, -0.03, 0.01));
    let init = Pose { r: dr.matrix() * s.gt.r, t: s.gt.t + Vector3::new(0.05, -0.02, 0.03) };
    let (p, c) = refine(&init, &s.k, &s.points, &s.pixels, None, &RefineConfig::default());
    let (re, ce) = errors(&p, &s.gt);
    assert!(re < 1e-7 && ce < 1e-7 && c < 1e-12, "{re} {ce} {c}");
    // Truncated loss with all points outside the threshold: nothing to do, pose unchanged.
    let far = Pose { r: s.gt.r, t: s.gt.t + Vector3::new(2.0, 0.0, 0.0) };
    let cfg = RefineConfig { loss: Loss::Truncated { threshold: 2.0 }, ..RefineConfig::default() };
    let (q, _) = refine(&far, &s.k, &s.points, &s.pixels, None, &cfg);
    assert_eq!(q, far);
}

#[test]
fn solvers_reject_degenerate_input() {
    let k = geloc_core::Intrinsics::new(500.0, 500.0, 256.0, 192.0).unwrap();
    let line: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 0.0, 5.0]).collect();
    let px: Vec<[f64; 2]> = (0..10).map(|i| [256.0 + 100.0 * i as f64 / 5.0, 192.0]).collect();
    assert!(epnp(&k, &line, &px).is_none());
    assert!(planar_safe_pnp(&k, &line, &px).is_none());
    let same = vec![[1.0, 2.0, 5.0]; 10];
    assert!(epnp(&k, &same, &px).is_none());
    assert!(epnp(&k, &line[..3], &px[..3]).is_none());
}
