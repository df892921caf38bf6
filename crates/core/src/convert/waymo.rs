//! Waymo Open Dataset cameras: `CameraCalibration.extrinsic` (row-major 4x4 camera-to-vehicle,
//! camera axes x forward / y left / z up), a vehicle-to-global pose (`CameraImage.pose`, the
//! vehicle at image time) and `intrinsic = [f_u, f_v, c_u, c_v, k1, k2, p1, p2, k3]`.
//!
//! `world_from_cam = vehicle_to_global * cam_to_vehicle * inv(A)` with `A` the Waymo ->
//! OpenCV axis change (as DUSt3R's `preprocess_waymo.py`). Waymo pixel coordinates put 0 at
//! the left edge of the first pixel (datasets.md §5.1), so the OpenCV principal point is
//! `c - 0.5`. Images are distorted; the distortion coefficients are returned, not applied.

use nalgebra::Matrix4;

use crate::convert::axes::{self, CameraAxes, WorldFromNativeCam};
use crate::{CoreError, Intrinsics, WorldFromCam};

/// Distortion coefficients `[k1, k2, p1, p2, k3]` (OpenCV model), carried but not applied.
pub type Distortion = [f64; 5];

/// The canonical pose of a Waymo camera from row-major 4x4 `cam_to_vehicle` and
/// `vehicle_to_global`.
pub fn world_from_cam(
    cam_to_vehicle: &[f64; 16],
    vehicle_to_global: &[f64; 16],
) -> Result<WorldFromCam, CoreError> {
    let c2v = WorldFromNativeCam::from_matrix4(&Matrix4::from_row_slice(cam_to_vehicle))?;
    let v2g = WorldFromNativeCam::from_matrix4(&Matrix4::from_row_slice(vehicle_to_global))?;
    let world_from_native = WorldFromNativeCam::from_isometry(v2g.isometry() * c2v.isometry());
    Ok(axes::world_from_cam(CameraAxes::Waymo, &world_from_native))
}

/// The inverse of [`world_from_cam`] given the vehicle pose: the camera-to-vehicle 4x4.
pub fn cam_to_vehicle(
    pose: &WorldFromCam,
    vehicle_to_global: &[f64; 16],
) -> Result<Matrix4<f64>, CoreError> {
    let native = axes::world_from_native(CameraAxes::Waymo, pose);
    let v2g = WorldFromNativeCam::from_matrix4(&Matrix4::from_row_slice(vehicle_to_global))?;
    Ok((v2g.inverse() * native).matrix4())
}

/// OpenCV pixel-centre intrinsics and distortion from the 9-number Waymo intrinsic vector.
pub fn intrinsics(intrinsic: &[f64]) -> Result<(Intrinsics, Distortion), CoreError> {
    let [fu, fv, cu, cv, k1, k2, p1, p2, k3] = intrinsic else {
        return Err(CoreError::Parse {
            what: "Waymo CameraCalibration.intrinsic",
            detail: format!("expected 9 numbers, got {}", intrinsic.len()),
        });
    };
    Ok((Intrinsics::new(*fu, *fv, cu - 0.5, cv - 0.5)?, [*k1, *k2, *p1, *p2, *k3]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    const IDENTITY: [f64; 16] =
        [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];

    #[test]
    fn front_camera_hand_example() {
        // Camera 1.5 m above the vehicle origin, looking forward (identity rotation in
        // Waymo axes); vehicle at global (100, 0, 0) facing +x. A global point 10 m ahead,
        // 2 m left and at height 2.5 m is, in OpenCV camera coordinates, (-2, -1, 10).
        let c2v = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.5, 0.0, 0.0, 0.0, 1.0];
        let v2g =
            [1.0, 0.0, 0.0, 100.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let pose = world_from_cam(&c2v, &v2g).unwrap();
        let p = pose.inverse().apply(&Point3::new(110.0, 2.0, 2.5));
        assert!((p - Point3::new(-2.0, -1.0, 10.0)).norm() < 1e-12);
        // The OpenCV optical axis (z) is the vehicle's forward direction.
        assert!((pose.apply_vector(&Vector3::z()) - Vector3::x()).norm() < 1e-15);
        let back = cam_to_vehicle(&pose, &v2g).unwrap();
        assert!((back - Matrix4::from_row_slice(&c2v)).abs().max() < 1e-12);
        let same = world_from_cam(&IDENTITY, &IDENTITY).unwrap();
        assert!((same.translation()).norm() == 0.0);
    }

    #[test]
    fn intrinsic_vector() {
        let v = [2055.0, 2055.0, 960.0, 640.0, -0.3, 0.1, 0.001, -0.002, 0.0];
        let (k, d) = intrinsics(&v).unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (2055.0, 2055.0, 959.5, 639.5));
        assert_eq!(d, [-0.3, 0.1, 0.001, -0.002, 0.0]);
        assert!(intrinsics(&v[..8]).is_err());
    }
}
