//! ARKitScenes `.traj` trajectories and pose interpolation at a timestamp.
//!
//! Each line is `timestamp rx ry rz tx ty tz`: an axis-angle rotation (radians, Rodrigues
//! vector) and a translation (metres) of the **world-to-camera** transform (Apple's
//! `TrajStringToMatrix` names it `w_to_p` and returns its inverse as the camera pose). Camera
//! axes are OpenCV-like (datasets.md §3.1).
//!
//! Interpolation ([`interpolate`]) works on camera-to-world poses, like DUSt3R's
//! `preprocess_arkitscenes.py`: the camera centre is interpolated linearly (scipy `interp1d`
//! kind "linear", no extrapolation), the rotation by slerp along the shortest arc. DUSt3R uses
//! `quaternion.squad` for the rotation; squad and slerp agree at the samples and differ by a
//! smooth second-order term in between (small at ARKit's 60 Hz trajectory rate).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::convert::parse_floats;
use crate::{CamFromWorld, CoreError, WorldFromCam};

/// One trajectory sample: timestamp (seconds) and canonical pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajPose {
    /// Timestamp in seconds as written in the file.
    pub timestamp: f64,
    /// Camera-to-world pose (OpenCV axes).
    pub world_from_cam: WorldFromCam,
}

const WHAT: &str = "ARKitScenes .traj line";

/// The canonical pose of a world-to-camera axis-angle `aa` and translation `t`.
pub fn world_from_cam(aa: [f64; 3], t: [f64; 3]) -> Result<WorldFromCam, CoreError> {
    if !aa.iter().chain(t.iter()).all(|v| v.is_finite()) {
        return Err(CoreError::NonFinite("axis-angle pose"));
    }
    let iso = Isometry3::from_parts(
        Translation3::from(Vector3::from(t)),
        UnitQuaternion::new(Vector3::from(aa)),
    );
    Ok(CamFromWorld::from_isometry(iso).inverse())
}

/// The inverse of [`world_from_cam`]: the world-to-camera (axis-angle, translation).
pub fn to_axis_angle(pose: &WorldFromCam) -> ([f64; 3], [f64; 3]) {
    let w2c = pose.inverse();
    let aa = w2c.isometry().rotation.scaled_axis();
    let t = w2c.translation();
    ([aa.x, aa.y, aa.z], [t.x, t.y, t.z])
}

/// Parse one `.traj` line (7 whitespace-separated numbers).
pub fn parse_traj_line(line: &str) -> Result<TrajPose, CoreError> {
    let v = parse_floats(line, WHAT)?;
    let [ts, rx, ry, rz, tx, ty, tz] = v[..] else {
        return Err(CoreError::Parse {
            what: WHAT,
            detail: format!("expected 7 numbers (ts rx ry rz tx ty tz), got {}", v.len()),
        });
    };
    Ok(TrajPose { timestamp: ts, world_from_cam: world_from_cam([rx, ry, rz], [tx, ty, tz])? })
}

/// Interpolate between two camera-to-world poses: `alpha = 0` gives `a`, `1` gives `b`
/// (slerp of the rotation along the shortest arc, lerp of the camera centre).
pub fn interpolate_pair(a: &WorldFromCam, b: &WorldFromCam, alpha: f64) -> WorldFromCam {
    let (qa, qb) = (a.isometry().rotation, b.isometry().rotation);
    // After the shortest-arc flip the 4-vectors are at most 90 degrees apart, so slerp is
    // always defined; the fallback only guards against exactly equal inputs.
    let q = qa.try_slerp(&qb, alpha, 1e-12).unwrap_or(qa);
    let t = a.translation() * (1.0 - alpha) + b.translation() * alpha;
    WorldFromCam::from_isometry(Isometry3::from_parts(Translation3::from(t), q))
}

/// The pose at `timestamp` from samples sorted by strictly increasing timestamp. A timestamp
/// equal to a sample returns that sample; one outside [first, last] is an error (no
/// extrapolation, as scipy `interp1d`'s default).
pub fn interpolate(poses: &[TrajPose], timestamp: f64) -> Result<WorldFromCam, CoreError> {
    if let Some(w) = poses
        .windows(2)
        .find(|w| w[0].timestamp.partial_cmp(&w[1].timestamp) != Some(std::cmp::Ordering::Less))
    {
        return Err(CoreError::InvalidGeometry(format!(
            "trajectory timestamps not strictly increasing at {} -> {}",
            w[0].timestamp, w[1].timestamp
        )));
    }
    let (Some(first), Some(last)) = (poses.first(), poses.last()) else {
        return Err(CoreError::InvalidGeometry("empty trajectory".into()));
    };
    if !(timestamp >= first.timestamp && timestamp <= last.timestamp) {
        return Err(CoreError::InvalidGeometry(format!(
            "timestamp {timestamp} outside the trajectory [{}, {}]",
            first.timestamp, last.timestamp
        )));
    }
    // First sample with timestamp >= the query; exists and is >= 1 unless it is sample 0.
    let i = poses.partition_point(|p| p.timestamp < timestamp);
    let b = &poses[i];
    if b.timestamp == timestamp || i == 0 {
        return Ok(b.world_from_cam);
    }
    let a = &poses[i - 1];
    let alpha = (timestamp - a.timestamp) / (b.timestamp - a.timestamp);
    Ok(interpolate_pair(&a.world_from_cam, &b.world_from_cam, alpha))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Point3};
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn traj_line_is_world_to_camera() {
        // Second sample: camera centre C = (2, 0, 0), camera-to-world rotation Rz(+90 deg).
        // World-to-camera: R = Rz(-90) (axis-angle (0, 0, -pi/2)), t = -R C = (0, 2, 0).
        let line = format!("1.0 0 0 {} 0 2 0", -FRAC_PI_2);
        let p = parse_traj_line(&line).unwrap();
        assert_eq!(p.timestamp, 1.0);
        assert!((p.world_from_cam.translation() - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12);
        let rz90 = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert!((p.world_from_cam.rotation() - rz90).abs().max() < 1e-12);
        assert!(parse_traj_line("1.0 0 0 0 0 0").is_err());
        assert!(parse_traj_line("1.0 0 0 x 0 0 0").is_err());
    }

    #[test]
    fn interpolation_hand_example() {
        let a = parse_traj_line("0.0 0 0 0 0 0 0").unwrap();
        let b = parse_traj_line(&format!("1.0 0 0 {} 0 2 0", -FRAC_PI_2)).unwrap();
        let poses = [a, b];
        // Half-way: centre (1, 0, 0) and rotation Rz(45 deg).
        let m = interpolate(&poses, 0.5).unwrap();
        assert!((m.translation() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let x = m.apply_vector(&Vector3::x());
        assert!((x - Vector3::new(h, h, 0.0)).norm() < 1e-12);
        // A quarter of the way: Rz(22.5 deg), centre (0.5, 0, 0).
        let q = interpolate(&poses, 0.25).unwrap();
        let ang = q.isometry().rotation.angle();
        assert!((ang - FRAC_PI_2 / 4.0).abs() < 1e-12);
        assert!((q.apply(&Point3::origin()) - Point3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        // Samples are returned exactly; no extrapolation; order is checked.
        assert_eq!(interpolate(&poses, 1.0).unwrap(), b.world_from_cam);
        assert_eq!(interpolate(&poses, 0.0).unwrap(), a.world_from_cam);
        assert!(interpolate(&poses, 1.01).is_err());
        assert!(interpolate(&poses, f64::NAN).is_err());
        assert!(interpolate(&[b, a], 0.5).is_err());
        assert!(interpolate(&[], 0.5).is_err());
    }
}
