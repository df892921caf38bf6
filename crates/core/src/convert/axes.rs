//! Camera-axis conventions and their change to OpenCV (x right, y down, z forward).
//!
//! * OpenGL / Habitat / pyrender / NeRF: x right, y up, z backward (the camera looks along -z).
//! * PyTorch3D (CO3D): +X left, +Y up, +Z forward.
//! * Waymo camera frame: x forward, y left, z up (camera_model.cc maps an image point to
//!   `(depth, -u_n depth, -v_n depth)`); DUSt3R's `preprocess_waymo.py` uses the same matrix
//!   `A = [[0,-1,0],[0,0,-1],[1,0,0]]` as [`CameraAxes::opencv_from_native`] here.
//!
//! A pose whose camera frame uses native axes is a `Transform<World, NativeCam>`;
//! `world_from_cam = world_from_native * native_from_opencv` (a fixed rotation on the right).
//! The world frame is untouched: only the camera's axes are renamed.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};

use crate::transform::World;
use crate::{Transform, WorldFromCam};

/// Marker: a camera frame with non-OpenCV axes (which ones is carried by [`CameraAxes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NativeCam;

/// A camera-to-world pose whose camera frame uses native (non-OpenCV) axes.
pub type WorldFromNativeCam = Transform<World, NativeCam>;

/// An upstream camera-axis convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraAxes {
    /// x right, y down, z forward (canonical).
    OpenCv,
    /// x right, y up, z backward (OpenGL, Habitat, pyrender).
    OpenGl,
    /// x left, y up, z forward (PyTorch3D, CO3D).
    PyTorch3d,
    /// x forward, y left, z up (Waymo camera frame).
    Waymo,
}

impl CameraAxes {
    /// The rotation taking native camera coordinates to OpenCV camera coordinates:
    /// `X_opencv = M X_native`.
    pub fn opencv_from_native(self) -> Matrix3<f64> {
        match self {
            CameraAxes::OpenCv => Matrix3::identity(),
            CameraAxes::OpenGl => Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
            CameraAxes::PyTorch3d => Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0),
            CameraAxes::Waymo => Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0),
        }
    }

    /// A point in native camera coordinates expressed in OpenCV camera coordinates.
    pub fn point_to_opencv(self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.opencv_from_native() * p.coords)
    }

    fn native_from_opencv(self) -> Isometry3<f64> {
        // The matrices are exact signed permutations, so the transpose is the exact inverse.
        let r = Rotation3::from_matrix_unchecked(self.opencv_from_native().transpose());
        Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_rotation_matrix(&r))
    }
}

/// The canonical pose of a camera whose pose was given with native camera axes.
pub fn world_from_cam(axes: CameraAxes, world_from_native: &WorldFromNativeCam) -> WorldFromCam {
    Transform::from_isometry(world_from_native.isometry() * axes.native_from_opencv())
}

/// The inverse of [`world_from_cam`]: the native-axes pose of a canonical camera.
pub fn world_from_native(axes: CameraAxes, world_from_cam: &WorldFromCam) -> WorldFromNativeCam {
    Transform::from_isometry(world_from_cam.isometry() * axes.native_from_opencv().inverse())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn matrices_are_rotations() {
        for a in [CameraAxes::OpenCv, CameraAxes::OpenGl, CameraAxes::PyTorch3d, CameraAxes::Waymo]
        {
            let m = a.opencv_from_native();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() == 0.0);
            assert_eq!(m.determinant(), 1.0);
        }
    }

    #[test]
    fn opengl_camera_hand_example() {
        // An OpenGL camera at world (0, 0, 3) with identity rotation looks along world -z.
        // World point (1, 2, 0) is 1 right, 2 up, 3 ahead: OpenCV coordinates (1, -2, 3).
        let gl = WorldFromNativeCam::from_rt(&Matrix3::identity(), &Vector3::new(0.0, 0.0, 3.0))
            .unwrap();
        let cv = world_from_cam(CameraAxes::OpenGl, &gl);
        let p = cv.inverse().apply(&Point3::new(1.0, 2.0, 0.0));
        assert!((p - Point3::new(1.0, -2.0, 3.0)).norm() < 1e-15);
        let back = world_from_native(CameraAxes::OpenGl, &cv);
        assert!((back.matrix4() - gl.matrix4()).abs().max() < 1e-15);
    }

    #[test]
    fn waymo_and_pytorch3d_points() {
        // Waymo: 10 m ahead, 2 m left, 1 m up -> OpenCV (-2, -1, 10).
        let p = CameraAxes::Waymo.point_to_opencv(&Point3::new(10.0, 2.0, 1.0));
        assert_eq!(p, Point3::new(-2.0, -1.0, 10.0));
        // PyTorch3D: 1 left, 2 up, 5 ahead -> OpenCV (-1, -2, 5).
        let p = CameraAxes::PyTorch3d.point_to_opencv(&Point3::new(1.0, 2.0, 5.0));
        assert_eq!(p, Point3::new(-1.0, -2.0, 5.0));
    }
}
