#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Property tests: angular errors agree with the textbook formulas; AUC is a recall average.

use geloc_core::metrics::{pose_auc, rotation_error_deg, translation_error_deg, TranslationSign};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

fn vec3() -> impl Strategy<Value = Vector3<f64>> {
    (-10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

proptest! {
    #[test]
    fn rotation_error_is_relative_angle(a in vec3(), b in vec3()) {
        let (ra, rb) = (Rotation3::new(a * 0.3), Rotation3::new(b * 0.3));
        let e = rotation_error_deg(ra.matrix(), rb.matrix());
        let expect = ra.angle_to(&rb).to_degrees();
        prop_assert!((e - expect).abs() < 1e-6);
        // LoFTR's formula agrees away from 0 and 180 degrees, where arccos is well conditioned.
        let cos = (((ra.inverse() * rb).matrix().trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
        if cos.abs() < 0.999 {
            prop_assert!((cos.acos().to_degrees() - e).abs() < 1e-9);
        }
    }

    #[test]
    fn translation_error_is_clipped_arccos(a in vec3(), b in vec3()) {
        prop_assume!(a.norm() > 1e-3 && b.norm() > 1e-3);
        let s = translation_error_deg(&a, &b, TranslationSign::Signed).unwrap();
        let f = translation_error_deg(&a, &b, TranslationSign::Folded).unwrap();
        let cos = (a.dot(&b) / (a.norm() * b.norm())).clamp(-1.0, 1.0);
        prop_assert!((s - cos.acos().to_degrees()).abs() < 1e-5);
        prop_assert!((f - s.min(180.0 - s)).abs() < 1e-12);
        prop_assert!((0.0..=180.0).contains(&s) && (0.0..=90.0).contains(&f));
    }

    #[test]
    fn auc_bounds_and_order(errs in proptest::collection::vec(0.0..40.0f64, 1..50)) {
        let a = pose_auc(&errs, &[5.0, 10.0, 20.0]).unwrap();
        // Independent check: LoFTR's trapezoid is the mean over [0, tau] of the recall curve
        // drawn piecewise linearly through (0, 0) and the points (e_(i), i / N) with
        // e_(i) < tau, then flat from the last such point to tau; integrate it by the midpoint
        // rule on 20000 samples.
        let mut e = errs.clone();
        e.sort_by(f64::total_cmp);
        let n = e.len() as f64;
        let recall = |x: f64, tau: f64| {
            let i = e.partition_point(|&v| v <= x); // samples at or below x
            if i == e.len() || e[i] >= tau {
                return i as f64 / n;
            }
            let (x0, y0) = if i == 0 { (0.0, 0.0) } else { (e[i - 1], i as f64 / n) };
            let (x1, y1) = (e[i], (i + 1) as f64 / n);
            if x1 > x0 { y0 + (y1 - y0) * (x - x0) / (x1 - x0) } else { y1 }
        };
        for (i, tau) in [5.0, 10.0, 20.0].iter().enumerate() {
            let m = 20000;
            let direct: f64 =
                (0..m).map(|j| recall((j as f64 + 0.5) * tau / m as f64, *tau)).sum::<f64>() / m as f64;
            prop_assert!((a[i] - direct).abs() < 1e-3, "{} vs {direct}", a[i]);
            prop_assert!((0.0..=1.0).contains(&a[i]));
        }
    }
}
