//! Every bad input of issue item 7 returns a typed error or NotApplicable, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{synth, Scene};
use geloc_core::{Cam2FromCam1, Intrinsics};
use geloc_corr3d2d::{solve, Corr3d2dError, NotApplicable, PnpInput, PnpOutcome, RansacConfig};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

fn both() -> [RansacConfig; 2] {
    [RansacConfig::paper(), RansacConfig::robust()]
}

fn uniform(n: usize) -> Vec<f64> {
    vec![1.0 / n as f64; n]
}

#[test]
fn too_few_correspondences_is_not_applicable() {
    let s = synth(1, 400, 0.5, 0.0, false, Scene::General);
    for n in [0usize, 1, 5, 6, 50] {
        let w = uniform(n.max(1));
        let inp = PnpInput {
            points: &s.points[..n],
            pixels: &s.pixels[..n],
            weights: &w[..n],
            k: s.k,
            prior: Some(s.prior),
        };
        for cfg in both() {
            let out = solve(&inp, &cfg, 0).unwrap();
            assert_eq!(
                out,
                PnpOutcome::NotApplicable(NotApplicable::TooFewCorrespondences { n, min: 50 })
            );
        }
    }
    // 51 is applicable.
    let w = uniform(51);
    let inp = PnpInput {
        points: &s.points[..51],
        pixels: &s.pixels[..51],
        weights: &w,
        k: s.k,
        prior: None,
    };
    assert!(matches!(solve(&inp, &RansacConfig::paper(), 0).unwrap(), PnpOutcome::Solved(_)));
    // Below the sample size with the gate lowered: a typed error.
    let w = uniform(5);
    let inp = PnpInput {
        points: &s.points[..5],
        pixels: &s.pixels[..5],
        weights: &w,
        k: s.k,
        prior: None,
    };
    let cfg = RansacConfig { min_correspondences: 0, ..RansacConfig::paper() };
    assert!(matches!(solve(&inp, &cfg, 0), Err(Corr3d2dError::TooFewPoints { needed: 6, .. })));
}

#[test]
fn collinear_and_coincident_points_are_errors() {
    let k = Intrinsics::new(500.0, 500.0, 255.5, 191.5).unwrap();
    let n = 100;
    let line: Vec<[f64; 3]> =
        (0..n).map(|i| [0.01 * i as f64, 0.02 * i as f64, 5.0 + 0.01 * i as f64]).collect();
    let same = vec![[0.3, -0.2, 4.0]; n];
    let px: Vec<[f64; 2]> = (0..n).map(|i| [100.0 + i as f64, 150.0 + 0.5 * i as f64]).collect();
    let w = uniform(n);
    for pts in [&line, &same] {
        let inp = PnpInput { points: pts, pixels: &px, weights: &w, k, prior: None };
        for cfg in both() {
            assert!(matches!(solve(&inp, &cfg, 0), Err(Corr3d2dError::DegeneratePoints(_))));
        }
    }
}

#[test]
fn non_finite_values_are_errors() {
    let s = synth(2, 400, 0.5, 0.0, false, Scene::General);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut pts = s.points.clone();
        pts[17][1] = bad;
        let mut px = s.pixels.clone();
        px[3][0] = bad;
        let mut w = s.weights.clone();
        w[9] = bad;
        for cfg in both() {
            let base = PnpInput {
                points: &s.points,
                pixels: &s.pixels,
                weights: &s.weights,
                k: s.k,
                prior: None,
            };
            let e = solve(&PnpInput { points: &pts, ..base }, &cfg, 0);
            assert_eq!(e, Err(Corr3d2dError::NonFinite { what: "points", index: 17 }));
            let e = solve(&PnpInput { pixels: &px, ..base }, &cfg, 0);
            assert_eq!(e, Err(Corr3d2dError::NonFinite { what: "pixels", index: 3 }));
            let e = solve(&PnpInput { weights: &w, ..base }, &cfg, 0);
            assert_eq!(e, Err(Corr3d2dError::NonFinite { what: "weights", index: 9 }));
            let k = Intrinsics { fx: bad, ..s.k };
            assert!(matches!(
                solve(&PnpInput { k, ..base }, &cfg, 0),
                Err(Corr3d2dError::InvalidIntrinsics(_))
            ));
            // A non-finite prior (built around the checked constructor).
            let iso =
                Isometry3::from_parts(Translation3::new(bad, 0.0, 0.0), UnitQuaternion::identity());
            let prior = Some(Cam2FromCam1::from_isometry(iso));
            assert!(matches!(
                solve(&PnpInput { prior, ..base }, &cfg, 0),
                Err(Corr3d2dError::InvalidPrior(_))
            ));
        }
    }
}

#[test]
fn bad_weights_and_lengths_are_errors() {
    let s = synth(3, 400, 0.5, 0.0, false, Scene::General);
    let n = s.points.len();
    let base = PnpInput {
        points: &s.points,
        pixels: &s.pixels,
        weights: &s.weights,
        k: s.k,
        prior: Some(s.prior),
    };
    let zeros = vec![0.0; n];
    let mut neg = s.weights.clone();
    neg[4] = -neg[4];
    let doubled: Vec<f64> = s.weights.iter().map(|w| 2.0 * w).collect();
    let mut few = vec![0.0; n];
    few[0] = 0.5;
    few[1] = 0.5;
    for cfg in both() {
        assert!(matches!(
            solve(&PnpInput { weights: &zeros, ..base }, &cfg, 0),
            Err(Corr3d2dError::WeightsNotNormalised { .. })
        ));
        assert!(matches!(
            solve(&PnpInput { weights: &neg, ..base }, &cfg, 0),
            Err(Corr3d2dError::NegativeWeight { index: 4, .. })
        ));
        assert!(matches!(
            solve(&PnpInput { weights: &doubled, ..base }, &cfg, 0),
            Err(Corr3d2dError::WeightsNotNormalised { .. })
        ));
        assert!(matches!(
            solve(&PnpInput { weights: &few, ..base }, &cfg, 0),
            Err(Corr3d2dError::TooFewPoints { got: 2, .. })
        ));
        let e = solve(&PnpInput { pixels: &s.pixels[..n - 1], ..base }, &cfg, 0);
        assert_eq!(
            e,
            Err(Corr3d2dError::LengthMismatch { what: "pixels", expected: n, got: n - 1 })
        );
        let e = solve(&PnpInput { weights: &s.weights[1..], ..base }, &cfg, 0);
        assert_eq!(
            e,
            Err(Corr3d2dError::LengthMismatch { what: "weights", expected: n, got: n - 1 })
        );
    }
}

#[test]
fn bad_config_is_an_error() {
    let s = synth(4, 400, 0.5, 0.0, false, Scene::General);
    let base =
        PnpInput { points: &s.points, pixels: &s.pixels, weights: &s.weights, k: s.k, prior: None };
    let p = RansacConfig::paper();
    for cfg in [
        RansacConfig { max_iterations: 0, ..p },
        RansacConfig { sample_size: 3, ..p },
        RansacConfig { threshold_px: 0.0, ..p },
        RansacConfig { threshold_px: f64::NAN, ..p },
        RansacConfig { tau: 0.0, ..p },
        RansacConfig { beta: -1.0, ..p },
        RansacConfig { confidence: 0.0, ..RansacConfig::robust() },
        RansacConfig { sample_size: 2, ..RansacConfig::robust() },
    ] {
        assert!(
            matches!(solve(&base, &cfg, 0), Err(Corr3d2dError::InvalidConfig { .. })),
            "{cfg:?}"
        );
    }
}

#[test]
fn unexplainable_pixels_get_no_false_support() {
    // Pixels that no rigid motion explains (mirrored u, scrambled v): a valid input, so no
    // error; the result must not claim support it does not have.
    let s = synth(5, 400, 0.0, 0.0, false, Scene::General);
    let px: Vec<[f64; 2]> = s.pixels.iter().map(|p| [511.0 - p[0], 10.0 * (p[0] % 7.0)]).collect();
    let inp = PnpInput { points: &s.points, pixels: &px, weights: &s.weights, k: s.k, prior: None };
    for cfg in both() {
        match solve(&inp, &cfg, 0).unwrap() {
            PnpOutcome::Solved(sol) => {
                assert_eq!(sol.num_inliers, sol.inliers.iter().filter(|&&b| b).count());
                assert!(sol.num_inliers < s.points.len() / 2, "{}", sol.num_inliers);
            }
            PnpOutcome::NotApplicable(r) => assert_eq!(r, NotApplicable::NoHypothesis),
        }
    }
}
