//! World-to-camera (extrinsics) vs camera-to-world (pose) matrices.
//!
//! Upstream files store one or the other (datasets.md §1.8 item 1): world-to-camera in
//! COLMAP, MVSNet / BlendedMVS `cam.txt`, RealEstate10K, StaticThings3D `poses/*.float3`,
//! ARKitScenes `.traj`, MegaDepth-1500 `poses`; camera-to-world in every DUSt3R-processed
//! `camera_pose` / `cam2world`, Habitat `R_cam2world`, WildRGB-D `cam_poses.txt`, ScanNet
//! `pose/*.txt`, 7-Scenes. Both use column vectors: world-to-camera means
//! X_cam = R X_world + t, camera-to-world means X_world = R X_cam + t.

use nalgebra::{Matrix3, Matrix4, Vector3};

use crate::{CamFromWorld, CoreError, WorldFromCam};

/// Which way an upstream 4x4 / 3x4 matrix maps points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseDirection {
    /// X_cam = R X_world + t (extrinsics).
    WorldToCam,
    /// X_world = R X_cam + t (camera pose).
    CamToWorld,
}

/// The canonical `world_from_cam` of a rotation and translation given in direction `dir`.
pub fn world_from_cam(
    dir: PoseDirection,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
) -> Result<WorldFromCam, CoreError> {
    match dir {
        PoseDirection::CamToWorld => WorldFromCam::from_rt(r, t),
        PoseDirection::WorldToCam => Ok(CamFromWorld::from_rt(r, t)?.inverse()),
    }
}

/// The canonical `world_from_cam` of a homogeneous 4x4 given in direction `dir`.
pub fn world_from_cam_matrix4(
    dir: PoseDirection,
    m: &Matrix4<f64>,
) -> Result<WorldFromCam, CoreError> {
    match dir {
        PoseDirection::CamToWorld => WorldFromCam::from_matrix4(m),
        PoseDirection::WorldToCam => Ok(CamFromWorld::from_matrix4(m)?.inverse()),
    }
}

/// From 12 numbers of a row-major 3x4 `[R | t]` (RealEstate10K, Waymo-style text dumps).
pub fn world_from_cam_row_major_3x4(
    dir: PoseDirection,
    m: &[f64; 12],
) -> Result<WorldFromCam, CoreError> {
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let t = Vector3::new(m[3], m[7], m[11]);
    world_from_cam(dir, &r, &t)
}

/// From 16 numbers of a row-major 4x4 (MVSNet `cam.txt`, Waymo protos, WildRGB-D rows).
pub fn world_from_cam_row_major_4x4(
    dir: PoseDirection,
    m: &[f64; 16],
) -> Result<WorldFromCam, CoreError> {
    world_from_cam_matrix4(dir, &Matrix4::from_row_slice(m))
}

/// The inverse of [`world_from_cam_matrix4`]: the homogeneous 4x4 in direction `dir`.
pub fn to_matrix4(pose: &WorldFromCam, dir: PoseDirection) -> Matrix4<f64> {
    match dir {
        PoseDirection::CamToWorld => pose.matrix4(),
        PoseDirection::WorldToCam => pose.inverse().matrix4(),
    }
}

/// The inverse of [`world_from_cam_row_major_3x4`].
pub fn to_row_major_3x4(pose: &WorldFromCam, dir: PoseDirection) -> [f64; 12] {
    let m = to_matrix4(pose, dir);
    let mut out = [0.0; 12];
    for (i, v) in out.iter_mut().enumerate() {
        *v = m[(i / 4, i % 4)];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn w2c_and_c2w_hand_example() {
        // A camera at world (0, 0, -2) looking along world +z (R = I): as camera-to-world
        // t = (0, 0, -2); as world-to-camera t = -R^T C = (0, 0, 2). World origin is 2 m ahead.
        let c2w = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, -2.0];
        let w2c = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0];
        let a = world_from_cam_row_major_3x4(PoseDirection::CamToWorld, &c2w).unwrap();
        let b = world_from_cam_row_major_3x4(PoseDirection::WorldToCam, &w2c).unwrap();
        assert!((a.matrix4() - b.matrix4()).abs().max() < 1e-15);
        let p = a.inverse().apply(&Point3::origin());
        assert!((p - Point3::new(0.0, 0.0, 2.0)).norm() < 1e-15);
        assert_eq!(to_row_major_3x4(&a, PoseDirection::WorldToCam), w2c);
    }

    #[test]
    fn rotated_w2c() {
        // R = 90 deg about z (x -> y), t = (1, 0, 0) world-to-camera. Camera centre
        // C = -R^T t = -(0, -1, 0) = (0, 1, 0).
        let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let pose = world_from_cam(PoseDirection::WorldToCam, &r, &Vector3::x()).unwrap();
        assert!((pose.translation() - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
        assert!((pose.rotation() - r.transpose()).abs().max() < 1e-15);
        assert!(world_from_cam(PoseDirection::WorldToCam, &(r * 2.0), &Vector3::x()).is_err());
    }
}
