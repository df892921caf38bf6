//! COLMAP: `images.txt` qvec (w, x, y, z) + tvec (world-to-camera, OpenCV axes) and
//! `cameras.txt` pinhole parameters with the pixel-edge principal point.
//!
//! COLMAP puts the image origin at the top-left *corner* of the top-left pixel, so its
//! principal point (and its 2D keypoints) are 0.5 px larger than in the OpenCV pixel-centre
//! convention (DUSt3R `opencv_to_colmap_intrinsics` adds 0.5, `colmap_to_opencv` subtracts it).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::{CamFromWorld, CoreError, Intrinsics, WorldFromCam};

/// The canonical pose of a COLMAP image: `qvec = (qw, qx, qy, qz)`, `tvec` world-to-camera.
/// The quaternion must have norm within 1e-3 of 1 (COLMAP writes unit quaternions with
/// ~6 significant digits); it is then normalised exactly.
pub fn world_from_cam(qvec: [f64; 4], tvec: [f64; 3]) -> Result<WorldFromCam, CoreError> {
    if !qvec.iter().chain(tvec.iter()).all(|v| v.is_finite()) {
        return Err(CoreError::NonFinite("COLMAP qvec/tvec"));
    }
    let q = Quaternion::new(qvec[0], qvec[1], qvec[2], qvec[3]);
    let n = q.norm();
    if (n - 1.0).abs() > 1e-3 {
        return Err(CoreError::InvalidRotation(format!(
            "COLMAP qvec {qvec:?} has norm {n:.6}, expected 1"
        )));
    }
    let iso = Isometry3::from_parts(
        Translation3::from(Vector3::from(tvec)),
        UnitQuaternion::from_quaternion(q),
    );
    Ok(CamFromWorld::from_isometry(iso).inverse())
}

/// The inverse of [`world_from_cam`]: (qvec with qw >= 0, tvec), world-to-camera.
pub fn to_colmap(pose: &WorldFromCam) -> ([f64; 4], [f64; 3]) {
    let w2c = pose.inverse();
    let q = w2c.isometry().rotation.into_inner();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    let t = w2c.translation();
    ([s * q.w, s * q.i, s * q.j, s * q.k], [t.x, t.y, t.z])
}

/// OpenCV pixel-centre intrinsics from COLMAP-convention ones (cx, cy minus 0.5).
pub fn opencv_from_colmap(k: &Intrinsics) -> Intrinsics {
    Intrinsics { cx: k.cx - 0.5, cy: k.cy - 0.5, ..*k }
}

/// COLMAP-convention intrinsics from OpenCV pixel-centre ones (cx, cy plus 0.5).
pub fn colmap_from_opencv(k: &Intrinsics) -> Intrinsics {
    Intrinsics { cx: k.cx + 0.5, cy: k.cy + 0.5, ..*k }
}

/// OpenCV pixel-centre intrinsics of an undistorted COLMAP camera: `SIMPLE_PINHOLE`
/// (f, cx, cy) or `PINHOLE` (fx, fy, cx, cy). Models with distortion are rejected: their
/// images must be undistorted first (e.g. MegaDepth's `image_undistorter` output).
pub fn pinhole_intrinsics(model: &str, params: &[f64]) -> Result<Intrinsics, CoreError> {
    let k = match (model, params) {
        ("SIMPLE_PINHOLE", [f, cx, cy]) => Intrinsics::new(*f, *f, *cx, *cy)?,
        ("PINHOLE", [fx, fy, cx, cy]) => Intrinsics::new(*fx, *fy, *cx, *cy)?,
        ("SIMPLE_PINHOLE" | "PINHOLE", _) => {
            return Err(CoreError::Parse {
                what: "COLMAP camera params",
                detail: format!("{model} with {} parameters", params.len()),
            })
        }
        _ => {
            return Err(CoreError::Parse {
                what: "COLMAP camera model",
                detail: format!("{model:?} is not an undistorted pinhole model"),
            })
        }
    };
    Ok(opencv_from_colmap(&k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn hand_worked_quaternion() {
        // q = (cos 45, 0, 0, sin 45): 90 deg about z, R = [[0,-1,0],[1,0,0],[0,0,1]].
        // t = (1, 2, 3) world-to-camera, so the camera centre C = -R^T t = (-2, 1, -3).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let pose = world_from_cam([h, 0.0, 0.0, h], [1.0, 2.0, 3.0]).unwrap();
        assert!((pose.translation() - Vector3::new(-2.0, 1.0, -3.0)).norm() < 1e-12);
        let x = pose.inverse().apply(&Point3::new(1.0, 0.0, 0.0));
        assert!((x - Point3::new(1.0, 3.0, 3.0)).norm() < 1e-12); // R (1,0,0) + t
        assert!(world_from_cam([2.0, 0.0, 0.0, 0.0], [0.0; 3]).is_err());
    }

    #[test]
    fn real_maupertuis_observation() {
        // naver/kapture samples/maupertuis/colmap (copy in shared/data/real/colmap):
        // camera 1 SIMPLE_PINHOLE 1919x1079 f=1847.53 cx=959.5 cy=539.5; image 1 (00.jpg)
        // qvec/tvec below; point3D 4 at (-2.11152, -6.31299, 33.1779) observed by image 1 at
        // COLMAP pixel (849.232, 61.3613). In OpenCV pixels the observation is 0.5 less.
        let k = pinhole_intrinsics("SIMPLE_PINHOLE", &[1847.53, 959.5, 539.5]).unwrap();
        assert_eq!((k.cx, k.cy), (959.0, 539.0));
        let pose = world_from_cam(
            [0.998245, -0.000889039, -0.0384732, -0.045019],
            [3.24777, -2.58119, -0.0457181],
        )
        .unwrap();
        let uv = k.project(&pose.inverse().apply(&Point3::new(-2.11152, -6.31299, 33.1779)));
        let uv = uv.unwrap();
        let (du, dv) = (uv.x - (849.232 - 0.5), uv.y - (61.3613 - 0.5));
        // COLMAP's own reprojection error of this observation is ~0.08 px.
        assert!((du * du + dv * dv).sqrt() < 0.15, "residual ({du}, {dv})");
        assert!(pinhole_intrinsics("SIMPLE_RADIAL", &[1.0, 2.0, 3.0, 0.1]).is_err());
        assert!(pinhole_intrinsics("PINHOLE", &[1.0, 2.0, 3.0]).is_err());
    }
}
