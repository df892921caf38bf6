//! The working pose type of the solvers: `X2 = R X1 + t` in plain f64 matrices.
//!
//! Solvers produce [`Pose`] values (rotation matrix and translation, no frame tags) because
//! they are built and compared in tight loops; conversion to and from the frame-tagged
//! [`geloc_core::Cam2FromCam1`] happens at the API boundary.

use geloc_core::{Cam2FromCam1, Intrinsics};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::Corr3d2dError;

/// A rigid transform `X2 = r X1 + t` (camera 1 into camera 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation matrix (orthonormal, det +1).
    pub r: Matrix3<f64>,
    /// Translation, metres.
    pub t: Vector3<f64>,
}

impl Pose {
    /// The identity pose.
    pub fn identity() -> Self {
        Self { r: Matrix3::identity(), t: Vector3::zeros() }
    }

    /// From a frame-tagged relative pose.
    pub fn from_cam2_from_cam1(p: &Cam2FromCam1) -> Self {
        Self { r: p.rotation(), t: p.translation() }
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.r.iter().chain(self.t.iter()).all(|v| v.is_finite())
    }

    /// Convert to the frame-tagged type; the rotation is re-orthonormalised exactly.
    /// Fails only for non-finite entries.
    pub fn to_cam2_from_cam1(&self) -> Result<Cam2FromCam1, Corr3d2dError> {
        if !self.is_finite() {
            return Err(Corr3d2dError::NonFinite { what: "pose", index: 0 });
        }
        let rot = Rotation3::from_matrix_eps(&self.r, 1e-12, 100, Rotation3::identity());
        Ok(Cam2FromCam1::from_isometry(Isometry3::from_parts(
            Translation3::from(self.t),
            UnitQuaternion::from_rotation_matrix(&rot),
        )))
    }

    /// Map a camera-1 point into camera 2.
    #[inline]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }

    /// The Frobenius norm of the difference of the 3x4 matrices `[R | t]`.
    pub fn frobenius_distance(&self, other: &Pose) -> f64 {
        ((self.r - other.r).norm_squared() + (self.t - other.t).norm_squared()).sqrt()
    }

    /// Rotation angle of `R_self R_other^T`, radians.
    pub fn rotation_angle_to(&self, other: &Pose) -> f64 {
        let m = self.r * other.r.transpose();
        // atan2 of the skew and symmetric parts: accurate near 0 (acos loses ~1e-8 rad there).
        let s = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]);
        (0.5 * s.norm()).atan2(0.5 * (m.trace() - 1.0))
    }

    /// Camera-2 centre in camera-1 coordinates, `-R^T t`.
    pub fn centre(&self) -> Vector3<f64> {
        -(self.r.transpose() * self.t)
    }
}

/// Squared reprojection error of camera-1 point `x` against pixel `(u, v)` in camera 2, or
/// `None` when the point is not in front of camera 2 (z <= 0 or not finite).
#[inline]
pub fn reproj_err2(pose: &Pose, k: &Intrinsics, x: &Vector3<f64>, uv: &[f64; 2]) -> Option<f64> {
    let p = pose.apply(x);
    if !(p.z > 0.0) {
        return None;
    }
    let iz = 1.0 / p.z;
    let du = k.fx * p.x * iz + k.cx - uv[0];
    let dv = k.fy * p.y * iz + k.cy - uv[1];
    let e = du * du + dv * dv;
    e.is_finite().then_some(e)
}
