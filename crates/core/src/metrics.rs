//! Relative-pose metrics as ReLoc3R / LoFTR compute them (datasets.md Part 2 §2.1).
//!
//! * Rotation error: the angle of `R_pred^T R_gt` in degrees. ReLoc3R takes the norm of the
//!   Rodrigues vector, LoFTR `arccos(clip((tr - 1) / 2, -1, 1))`; both are the same angle. It
//!   is computed here as `atan2(|skew part|, (tr - 1) / 2)`, which needs no clipping and stays
//!   accurate near 0 and 180 degrees.
//! * Translation error: the angle between the two translation directions,
//!   `arccos(clip(dot / (|a| |b|), -1, 1))` in degrees. LoFTR clips; ReLoc3R does not (a cosine
//!   a rounding step above 1 gives NaN there). It is computed here as
//!   `atan2(|a x b|, a . b)`: the same angle, never NaN (so no clipping is needed), and exact
//!   for parallel vectors where the clipped arccos returns ~1e-6 degrees of rounding noise.
//!   [`TranslationSign::Folded`] applies LoFTR / NoPoSplat's `min(e, 180 - e)` (essential
//!   matrices fix the direction only up to sign); [`TranslationSign::Signed`] is ReLoc3R's
//!   (the regressor predicts the sign, no folding). A zero or non-finite translation has no
//!   direction: the error is `None` (counted as infinite, i.e. a failure, by [`pose_error`]).
//! * AUC@τ: LoFTR's `error_auc` (identical in ReLoc3R and NoPoSplat `pose_auc`) on the pose
//!   error `max(rotation, translation)`; see [`pose_auc`].
//!
//! The pose passed in can be any relative transform (`cam2_from_cam1` or ReLoc3R's
//! `cam1_from_cam2`), as long as prediction and ground truth are the same kind.

use nalgebra::{Matrix3, Vector3};

use crate::{CoreError, Transform};

/// The thresholds of the reported AUCs, degrees.
pub const AUC_THRESHOLDS_DEG: [f64; 3] = [5.0, 10.0, 20.0];

/// How the translation angle treats the sign of the direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TranslationSign {
    /// ReLoc3R: the angle in [0, 180] as is.
    Signed,
    /// LoFTR / NoPoSplat: `min(e, 180 - e)`, in [0, 90].
    Folded,
}

/// Rotation angle error in degrees between two rotation matrices, in [0, 180].
pub fn rotation_error_deg(r_pred: &Matrix3<f64>, r_gt: &Matrix3<f64>) -> f64 {
    let d = r_pred.transpose() * r_gt;
    let cos = (d.trace() - 1.0) / 2.0;
    let sin = 0.5
        * Vector3::new(d[(2, 1)] - d[(1, 2)], d[(0, 2)] - d[(2, 0)], d[(1, 0)] - d[(0, 1)]).norm();
    sin.atan2(cos).to_degrees()
}

/// Angle in degrees between two translation directions; `None` if either has no direction.
pub fn translation_error_deg(
    t_pred: &Vector3<f64>,
    t_gt: &Vector3<f64>,
    sign: TranslationSign,
) -> Option<f64> {
    let n = t_pred.norm() * t_gt.norm();
    if !(n > 0.0 && n.is_finite()) {
        return None;
    }
    let e = t_pred.cross(t_gt).norm().atan2(t_pred.dot(t_gt)).to_degrees();
    Some(match sign {
        TranslationSign::Signed => e,
        TranslationSign::Folded => e.min(180.0 - e),
    })
}

/// Rotation and translation errors of one pair, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    /// Rotation angle error.
    pub rotation_deg: f64,
    /// Translation direction error (infinite when undefined).
    pub translation_deg: f64,
}

impl PoseError {
    /// `max(rotation, translation)`, the quantity the AUC is computed on.
    pub fn max_deg(&self) -> f64 {
        self.rotation_deg.max(self.translation_deg)
    }
}

/// Errors of a predicted relative pose against the ground truth of the same frames.
pub fn pose_error<To, From>(
    pred: &Transform<To, From>,
    gt: &Transform<To, From>,
    sign: TranslationSign,
) -> PoseError {
    PoseError {
        rotation_deg: rotation_error_deg(&pred.rotation(), &gt.rotation()),
        translation_deg: translation_error_deg(&pred.translation(), &gt.translation(), sign)
            .unwrap_or(f64::INFINITY),
    }
}

/// LoFTR's `error_auc`: `errors = [0] + sorted(e)`, `recall = linspace(0, 1, N + 1)`; for
/// each threshold τ, `k = searchsorted(errors, τ)` (first index with error >= τ),
/// `AUC_τ = trapz(recall[:k] + [recall[k-1]], errors[:k] + [τ]) / τ`.
///
/// NaN errors count as +infinity (failures). Negative errors and non-positive or non-finite
/// thresholds are rejected. An empty list gives 0 for every threshold (numpy gives the same).
pub fn pose_auc(errors: &[f64], thresholds: &[f64]) -> Result<Vec<f64>, CoreError> {
    if let Some(e) = errors.iter().find(|e| **e < 0.0) {
        return Err(CoreError::InvalidGeometry(format!("negative pose error {e}")));
    }
    if let Some(t) = thresholds.iter().find(|t| !(**t > 0.0 && t.is_finite())) {
        return Err(CoreError::InvalidGeometry(format!("AUC threshold {t} must be > 0")));
    }
    let mut e: Vec<f64> = std::iter::once(0.0)
        .chain(errors.iter().map(|&x| if x.is_nan() { f64::INFINITY } else { x }))
        .collect();
    e.sort_by(f64::total_cmp);
    let n = errors.len();
    let recall = |i: usize| if n == 0 { 0.0 } else { i as f64 / n as f64 };
    Ok(thresholds
        .iter()
        .map(|&tau| {
            let k = e.partition_point(|&x| x < tau); // >= 1 because e[0] = 0 < tau
            let mut area = 0.0;
            for i in 1..k {
                area += (e[i] - e[i - 1]) * (recall(i) + recall(i - 1)) / 2.0;
            }
            // Closing segment from the last error below tau to tau at constant recall.
            area += (tau - e[k - 1]) * recall(k - 1);
            area / tau
        })
        .collect())
}

/// AUC@5, @10, @20 of a list of pose errors (degrees).
pub fn auc_5_10_20(errors: &[f64]) -> Result<[f64; 3], CoreError> {
    let v = pose_auc(errors, &AUC_THRESHOLDS_DEG)?;
    Ok([v[0], v[1], v[2]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transform::{cam1_from_cam2, cam2_from_cam1};
    use crate::WorldFromCam;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn auc_hand_computed() {
        // errors [12, 1, 30, 6, 3] -> sorted with 0: [0, 1, 3, 6, 12, 30],
        // recall [0, .2, .4, .6, .8, 1].
        // AUC@5:  x = [0,1,3,5],       y = [0,.2,.4,.4]:
        //         .1 + .6 + .8 = 1.5 -> 1.5/5 = 0.3
        // AUC@10: x = [0,1,3,6,10],    y = [0,.2,.4,.6,.6]:
        //         .1 + .6 + 1.5 + 2.4 = 4.6 -> 0.46
        // AUC@20: x = [0,1,3,6,12,20], y = [0,.2,.4,.6,.8,.8]:
        //         .1 + .6 + 1.5 + 4.2 + 6.4 = 12.8 -> 0.64
        let a = auc_5_10_20(&[12.0, 1.0, 30.0, 6.0, 3.0]).unwrap();
        for (got, want) in a.iter().zip([0.3, 0.46, 0.64]) {
            assert!((got - want).abs() < 1e-12, "{a:?}");
        }
        // An error exactly at the threshold is not below it (searchsorted side='left'):
        // [5, 5] at 5: x = [0, 5], y = [0, 0] -> 0; at 10: x = [0,5,5,10], y = [0,.5,1,1]
        // -> 1.25 + 0 + 5 = 6.25 -> 0.625.
        let b = pose_auc(&[5.0, 5.0], &[5.0, 10.0]).unwrap();
        assert_eq!(b[0], 0.0);
        assert!((b[1] - 0.625).abs() < 1e-12);
        // NaN and infinity are failures: [NaN, 0] at 10 -> x = [0, 0, 10], y = [0, .5, .5]
        // -> 5 / 10 = 0.5.
        assert!((pose_auc(&[f64::NAN, 0.0], &[10.0]).unwrap()[0] - 0.5).abs() < 1e-12);
        assert_eq!(auc_5_10_20(&[]).unwrap(), [0.0; 3]);
        assert!(pose_auc(&[-1.0], &[5.0]).is_err());
        assert!(pose_auc(&[1.0], &[0.0]).is_err());
    }

    #[test]
    fn angles_hand_computed() {
        let r30 = *Rotation3::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians()).matrix();
        assert!((rotation_error_deg(&r30, &Matrix3::identity()) - 30.0).abs() < 1e-12);
        let r180 = *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix();
        assert!((rotation_error_deg(&Matrix3::identity(), &r180) - 180.0).abs() < 1e-9);
        // Tiny angles stay accurate (arccos of (tr-1)/2 would lose them): 1e-7 degrees.
        let tiny = *Rotation3::from_axis_angle(&Vector3::y_axis(), 1e-7f64.to_radians()).matrix();
        assert!((rotation_error_deg(&tiny, &Matrix3::identity()) - 1e-7).abs() < 1e-15);

        let (a, b) = (Vector3::new(1.0, 0.0, 0.0), Vector3::new(-1.0, 1.0, 0.0));
        let s = translation_error_deg(&a, &b, TranslationSign::Signed).unwrap();
        let f = translation_error_deg(&a, &b, TranslationSign::Folded).unwrap();
        assert!((s - 135.0).abs() < 1e-12 && (f - 45.0).abs() < 1e-12);
        // Parallel vectors give ~0 to rounding (the clipped arccos gives 8.5e-7 deg here).
        let c = Vector3::new(0.1, 0.2, 0.3);
        let e = translation_error_deg(&c, &(c * 3.0), TranslationSign::Signed).unwrap();
        assert!(e < 1e-12, "{e}");
        assert_eq!(translation_error_deg(&a, &Vector3::zeros(), TranslationSign::Signed), None);
    }

    #[test]
    fn pose_error_of_relative_poses() {
        let w1 = WorldFromCam::identity();
        let w2 = WorldFromCam::from_rt(
            Rotation3::from_axis_angle(&Vector3::y_axis(), 0.2).matrix(),
            &Vector3::new(1.0, 0.0, 0.0),
        )
        .unwrap();
        let gt = cam2_from_cam1(&w1, &w2);
        assert_eq!(pose_error(&gt, &gt, TranslationSign::Signed).max_deg(), 0.0);
        // Inverse relative pose (pose2to1) has the same rotation angle.
        let inv = cam1_from_cam2(&w1, &w2);
        assert!((inv.matrix4() - gt.inverse().matrix4()).abs().max() < 1e-15);
        let wrong = Transform::from_rt(&gt.rotation(), &(-gt.translation())).unwrap();
        let e = pose_error(&wrong, &gt, TranslationSign::Signed);
        assert!(e.rotation_deg == 0.0 && (e.translation_deg - 180.0).abs() < 1e-9);
        assert!(pose_error(&wrong, &gt, TranslationSign::Folded).max_deg() < 1e-6);
    }
}
