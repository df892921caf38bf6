//! Weighted RANSAC: exact recovery, noise, outliers, planar scenes, reproducibility.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{errors, synth, Scene, Synth};
use geloc_corr3d2d::{solve, PnpInput, PnpOutcome, PnpSolution, Pose, RansacConfig, StopReason};

fn input(s: &Synth) -> PnpInput<'_> {
    PnpInput {
        points: &s.points,
        pixels: &s.pixels,
        weights: &s.weights,
        k: s.k,
        prior: Some(s.prior),
    }
}

fn solved(s: &Synth, cfg: &RansacConfig, seed: u64) -> PnpSolution {
    match solve(&input(s), cfg, seed).unwrap() {
        PnpOutcome::Solved(sol) => sol,
        other => panic!("not solved: {other:?}"),
    }
}

fn err(sol: &PnpSolution, s: &Synth) -> (f64, f64) {
    errors(&Pose::from_cam2_from_cam1(&sol.pose), &s.gt)
}

#[test]
fn exact_recovery_at_zero_noise_both_modes_and_scenes() {
    for scene in [Scene::General, Scene::Planar] {
        for seed in 0..10 {
            let s = synth(seed, 600, 0.0, 0.0, false, scene);
            for cfg in [RansacConfig::paper(), RansacConfig::robust()] {
                let sol = solved(&s, &cfg, seed);
                let (re, ce) = err(&sol, &s);
                assert!(re < 1e-5 && ce < 1e-6, "{scene:?} {:?} seed {seed}: {re} {ce}", cfg.mode);
                assert_eq!(sol.num_inliers, s.points.len());
                assert!(sol.inliers.iter().all(|&b| b));
            }
        }
    }
}

#[test]
fn error_bounds_at_half_pixel_noise() {
    for scene in [Scene::General, Scene::Planar] {
        for seed in 0..10 {
            let s = synth(50 + seed, 1500, 0.5, 0.0, false, scene);
            let r = solved(&s, &RansacConfig::robust(), seed);
            let (re, ce) = err(&r, &s);
            assert!(re < 0.1 && ce < 0.05, "robust {scene:?} seed {seed}: {re} deg {ce} m");
            let p = solved(&s, &RansacConfig::paper(), seed);
            let (re, ce) = err(&p, &s);
            assert!(re < 2.0 && ce < 0.10, "paper {scene:?} seed {seed}: {re} deg {ce} m");
        }
    }
}

#[test]
fn outliers_with_informative_weights() {
    for (frac, need_robust, need_paper) in [(0.3, 10, 10), (0.6, 10, 9), (0.8, 10, 7)] {
        let (mut ok_r, mut ok_p) = (0, 0);
        for seed in 0..10 {
            let s = synth(300 + seed, 1500, 0.5, frac, true, Scene::General);
            let success = |sol: &PnpSolution| {
                let (re, ce) = err(sol, &s);
                re < 5.0 && ce < 0.10
            };
            let r = solved(&s, &RansacConfig::robust(), seed);
            ok_r += usize::from(success(&r));
            // Robust inliers are (almost) exactly the true inliers.
            let wrong = r.inliers.iter().zip(&s.is_outlier).filter(|(i, o)| **i && **o).count();
            assert!(wrong * 50 < r.num_inliers, "frac {frac}: {wrong} outliers accepted");
            ok_p += usize::from(success(&solved(&s, &RansacConfig::paper(), seed)));
        }
        assert!(ok_r >= need_robust, "robust at {frac}: {ok_r}/10");
        assert!(ok_p >= need_paper, "paper at {frac}: {ok_p}/10");
    }
}

#[test]
fn prosac_and_larger_samples_work_on_planar_outlier_scenes() {
    for seed in 0..5 {
        let s = synth(400 + seed, 1200, 0.5, 0.5, true, Scene::Planar);
        for cfg in [
            RansacConfig { prosac: true, ..RansacConfig::robust() },
            RansacConfig { sample_size: 5, ..RansacConfig::robust() },
            RansacConfig { prior_hypothesis: false, ..RansacConfig::robust() },
        ] {
            let sol = solved(&s, &cfg, seed);
            let (re, ce) = err(&sol, &s);
            assert!(re < 0.5 && ce < 0.05, "seed {seed} {cfg:?}: {re} {ce}");
        }
    }
}

#[test]
fn same_seed_same_result_bitwise() {
    let s = synth(77, 1500, 0.5, 0.6, true, Scene::General);
    for cfg in [RansacConfig::paper(), RansacConfig::robust()] {
        let a = solved(&s, &cfg, 5);
        let b = solved(&s, &cfg, 5);
        assert_eq!(a, b);
        assert_eq!(a.pose.rotation(), b.pose.rotation());
        assert_eq!(a.score.to_bits(), b.score.to_bits());
    }
    // Paper mode: a different seed draws different samples, hence (almost surely) a
    // different best minimal pose.
    let a = solved(&s, &RansacConfig::paper(), 5);
    let c = solved(&s, &RansacConfig::paper(), 6);
    assert_ne!(a.pose, c.pose);
}

#[test]
fn paper_mode_runs_all_iterations_and_reports_paper_score() {
    let s = synth(9, 800, 0.5, 0.3, true, Scene::General);
    let sol = solved(&s, &RansacConfig::paper(), 1);
    assert_eq!(sol.iterations, 50);
    assert_eq!(sol.stop, StopReason::MaxIterations);
    let p = Pose::from_cam2_from_cam1(&sol.pose);
    let prior = Pose::from_cam2_from_cam1(&s.prior);
    let expect = sol.num_inliers as f64 + 0.5 * (-p.frobenius_distance(&prior) / 10.0).exp();
    assert!((sol.score - expect).abs() < 1e-9);
    assert!(sol.score - sol.num_inliers as f64 <= 0.5);
    // Robust mode with no outliers stops early on confidence.
    let clean = synth(9, 800, 0.5, 0.0, false, Scene::General);
    let r = solved(&clean, &RansacConfig::robust(), 1);
    assert_eq!(r.stop, StopReason::Confident);
    assert!(r.iterations < 50);
}

/// Replays fixed hypotheses, one per sample.
struct Scripted {
    poses: Vec<Pose>,
    i: usize,
}

impl geloc_corr3d2d::ransac::estimator::Estimator for Scripted {
    fn sample_size(&self) -> usize {
        6
    }
    fn estimate(&mut self, _sample: &[usize], out: &mut Vec<Pose>) {
        out.clear();
        out.push(self.poses[self.i % self.poses.len()]);
        self.i += 1;
    }
}

#[test]
fn paper_selection_is_strict_first_best_and_prior_breaks_ties() {
    use geloc_corr3d2d::ransac::consensus::Consensus;
    use geloc_corr3d2d::ransac::estimator::Data;
    use geloc_corr3d2d::ransac::paper::run_with;
    let s = synth(21, 600, 0.0, 0.0, false, Scene::General);
    let data = Data { k: &s.k, points: &s.points, pixels: &s.pixels };
    let exact = s.gt;
    // Same inlier count (all), slightly different pose.
    let tilt = nalgebra::Rotation3::from_scaled_axis(nalgebra::Vector3::new(1e-5, 0.0, 0.0));
    let near = Pose { r: tilt.matrix() * s.gt.r, t: s.gt.t };
    let cfg = RansacConfig { max_iterations: 4, ..RansacConfig::paper() };
    let run = |prior: Option<Pose>, poses: Vec<Pose>| {
        let cons = Consensus::new(data, &s.weights, 2.0, prior, 0.5, 10.0);
        assert_eq!(cons.count_inliers(&near), s.points.len());
        let mut est = Scripted { poses, i: 0 };
        run_with(&cfg, &cons, &mut est, |_, _| true, 0).unwrap().pose
    };
    // Without a prior all scores tie: the first hypothesis is kept.
    assert_eq!(run(None, vec![near, exact]), near);
    assert_eq!(run(None, vec![exact, near]), exact);
    // With the prior at `exact`, its prior term is larger and breaks the tie in its favour.
    assert_eq!(run(Some(exact), vec![near, exact]), exact);
    // A hypothesis with fewer inliers never wins, whatever the prior term.
    let off = Pose { r: s.gt.r, t: s.gt.t + nalgebra::Vector3::new(0.5, 0.0, 0.0) };
    assert_eq!(run(Some(off), vec![exact, off]), exact);
}
