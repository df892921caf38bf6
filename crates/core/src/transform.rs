//! Rigid transforms named by the frames they map between.
//!
//! `Transform<To, From>` maps points expressed in frame `From` into frame `To`
//! (column vectors: x_to = R x_from + t). Composition checks frames at compile time:
//! `Transform<A, B> * Transform<B, C> = Transform<A, C>`.
//!
//! The canonical pose of a view is [`WorldFromCam`]. The relative pose of a pair
//! (view 1, view 2) is [`Cam2FromCam1`] = inv(world_from_cam2) * world_from_cam1: it maps
//! camera-1 points into camera 2 and is what PnP on view-1 points and view-2 pixels returns.

use std::fmt;
use std::marker::PhantomData;
use std::ops::Mul;

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

use crate::CoreError;

/// Marker: the world frame of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct World;
/// Marker: a camera frame (OpenCV axes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cam;
/// Marker: the camera frame of the first view of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cam1;
/// Marker: the camera frame of the second view of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cam2;

/// A rigid transform mapping points of frame `From` into frame `To`.
pub struct Transform<To, From> {
    iso: Isometry3<f64>,
    _frames: PhantomData<fn(From) -> To>,
}

/// Camera-to-world: the canonical pose of a view.
pub type WorldFromCam = Transform<World, Cam>;
/// World-to-camera (extrinsics).
pub type CamFromWorld = Transform<Cam, World>;
/// Relative pose of a pair: camera-1 points into camera 2.
pub type Cam2FromCam1 = Transform<Cam2, Cam1>;
/// Inverse relative pose: camera-2 points into camera 1 (ReLoc3R's `pose2to1`).
pub type Cam1FromCam2 = Transform<Cam1, Cam2>;

impl<To, From> Clone for Transform<To, From> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<To, From> Copy for Transform<To, From> {}
impl<To, From> PartialEq for Transform<To, From> {
    fn eq(&self, other: &Self) -> bool {
        self.iso == other.iso
    }
}
impl<To, From> fmt::Debug for Transform<To, From> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Transform")
            .field("to", &std::any::type_name::<To>())
            .field("from", &std::any::type_name::<From>())
            .field("iso", &self.iso)
            .finish()
    }
}

impl<To, From> Transform<To, From> {
    /// Wrap an isometry.
    pub fn from_isometry(iso: Isometry3<f64>) -> Self {
        Self { iso, _frames: PhantomData }
    }

    /// The identity.
    pub fn identity() -> Self {
        Self::from_isometry(Isometry3::identity())
    }

    /// From a rotation matrix and translation; rejects non-finite or non-orthonormal R
    /// (|R^T R - I|_max > 1e-6 or det R <= 0); R is stored as a unit quaternion.
    pub fn from_rt(r: &Matrix3<f64>, t: &Vector3<f64>) -> Result<Self, CoreError> {
        if !r.iter().all(|v| v.is_finite()) {
            return Err(CoreError::NonFinite("rotation"));
        }
        if !t.iter().all(|v| v.is_finite()) {
            return Err(CoreError::NonFinite("translation"));
        }
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > 1e-6 {
            return Err(CoreError::InvalidRotation(format!("|R^T R - I|_max = {err:.3e}")));
        }
        let det = r.determinant();
        if det <= 0.0 {
            return Err(CoreError::InvalidRotation(format!("det R = {det:.6} (a reflection)")));
        }
        // Shepperd's quaternion of R, renormalised: exact (to rounding) for exact rotations,
        // within O(1e-6) of R for the near-orthonormal matrices accepted above. (An iterative
        // projection from the identity lost ~1e-12 and is ill-conditioned at 180 degrees.)
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
        let q = UnitQuaternion::new_normalize(q.into_inner());
        Ok(Self::from_isometry(Isometry3::from_parts(Translation3::from(*t), q)))
    }

    /// From a row-major 3x4 or 4x4 matrix `[R | t]` (the last row of a 4x4 must be 0 0 0 1).
    pub fn from_matrix4(m: &Matrix4<f64>) -> Result<Self, CoreError> {
        let last = m.fixed_view::<1, 4>(3, 0);
        if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
            return Err(CoreError::InvalidGeometry(format!(
                "last row of a rigid 4x4 must be [0 0 0 1], got {last:?}"
            )));
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
        let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into();
        Self::from_rt(&r, &t)
    }

    /// The underlying isometry.
    pub fn isometry(&self) -> &Isometry3<f64> {
        &self.iso
    }

    /// Rotation matrix.
    pub fn rotation(&self) -> Matrix3<f64> {
        *self.iso.rotation.to_rotation_matrix().matrix()
    }

    /// Translation vector.
    pub fn translation(&self) -> Vector3<f64> {
        self.iso.translation.vector
    }

    /// Homogeneous 4x4 matrix.
    pub fn matrix4(&self) -> Matrix4<f64> {
        self.iso.to_homogeneous()
    }

    /// The inverse transform, `To` and `From` swapped.
    pub fn inverse(&self) -> Transform<From, To> {
        Transform::from_isometry(self.iso.inverse())
    }

    /// Map a point of `From` into `To`.
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        self.iso * p
    }

    /// Map a direction (rotation only).
    pub fn apply_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.iso.rotation * v
    }

    /// Reinterpret the frames (e.g. a `WorldFromCam` as the pose of view 1).
    pub fn relabel<To2, From2>(&self) -> Transform<To2, From2> {
        Transform::from_isometry(self.iso)
    }
}

impl<A, B, C> Mul<Transform<B, C>> for Transform<A, B> {
    type Output = Transform<A, C>;
    fn mul(self, rhs: Transform<B, C>) -> Transform<A, C> {
        Transform::from_isometry(self.iso * rhs.iso)
    }
}

/// Relative pose of a pair: `cam2_from_cam1 = inv(world_from_cam2) * world_from_cam1`.
pub fn cam2_from_cam1(
    world_from_cam1: &WorldFromCam,
    world_from_cam2: &WorldFromCam,
) -> Cam2FromCam1 {
    Transform::from_isometry(world_from_cam2.isometry().inverse() * world_from_cam1.isometry())
}

/// ReLoc3R's `pose2to1`: `cam1_from_cam2 = inv(world_from_cam1) * world_from_cam2`, mapping
/// camera-2 points into camera 1 (the inverse of [`cam2_from_cam1`]).
pub fn cam1_from_cam2(
    world_from_cam1: &WorldFromCam,
    world_from_cam2: &WorldFromCam,
) -> Cam1FromCam2 {
    Transform::from_isometry(world_from_cam1.isometry().inverse() * world_from_cam2.isometry())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_pose_maps_cam1_points_to_cam2() {
        let w1 = WorldFromCam::from_rt(&Matrix3::identity(), &Vector3::new(1.0, 0.0, 0.0)).unwrap();
        let w2 =
            WorldFromCam::from_rt(&Matrix3::identity(), &Vector3::new(0.0, 0.0, -1.0)).unwrap();
        let rel = cam2_from_cam1(&w1, &w2);
        // Point at cam1 origin = world (1,0,0) = cam2 (1,0,1).
        let p = rel.apply(&Point3::origin());
        assert!((p - Point3::new(1.0, 0.0, 1.0)).norm() < 1e-12);
        let id: Transform<World, World> = w1 * w1.inverse();
        assert!((id.matrix4() - Matrix4::identity()).abs().max() < 1e-12);
    }

    #[test]
    fn rejects_reflection_and_nonorthonormal() {
        let refl = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!(WorldFromCam::from_rt(&refl, &Vector3::zeros()).is_err());
        let scaled = Matrix3::identity() * 1.1;
        assert!(WorldFromCam::from_rt(&scaled, &Vector3::zeros()).is_err());
    }
}
