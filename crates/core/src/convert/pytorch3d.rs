//! CO3D / PyTorch3D cameras: row-vector world-to-camera R, T and NDC intrinsics.
//!
//! Pose (co3d `data_types.py`, co3d issue #84): `X_cam = X_world @ R + T` with row vectors and
//! PyTorch3D camera axes (+X left, +Y up, +Z forward). In column form X_p3d = R^T X_world + T,
//! and with `D = diag(-1, -1, 1)` (PyTorch3D -> OpenCV axes) the OpenCV world-to-camera is
//! `R_cv = D R^T`, `t_cv = D T` (pytorch3d `_opencv_from_cameras_projection`; DUSt3R's
//! `preprocess_co3d.py` uses a copy of it). `R` is the 3x3 exactly as stored in the
//! annotation (`R[i][j]` = row i, column j).
//!
//! Intrinsics (pytorch3d `json_index_dataset.py::_get_pytorch3d_camera`): with half size
//! `(W/2, H/2)` and `s = (W/2, H/2)` for `ndc_norm_image_bounds` or `s = min(W, H)/2` on both
//! axes for `ndc_isotropic` (CO3Dv2), `f_px = f_ndc s` and `c = (W/2, H/2) - p_ndc s`.
//! That `c` is in PyTorch3D's screen space, whose origin is the top-left *corner* of the
//! top-left pixel (pytorch3d `cameras.md`; pytorch3d issue #1543), so the OpenCV pixel-centre
//! principal point is `c - 0.5`. This converter subtracts the 0.5; DUSt3R's processed CO3D
//! `camera_intrinsics` do not, so their cx, cy are 0.5 px larger than ours (a documented
//! upstream bug this project fixes, not copies).

use nalgebra::{Matrix3, Vector3};

use crate::convert::axes::CameraAxes;
use crate::{CamFromWorld, CoreError, Intrinsics, WorldFromCam};

/// PyTorch3D NDC intrinsics format (CO3D annotation field `intrinsics_format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NdcFormat {
    /// `ndc_isotropic`: both axes scaled by min(W, H)/2 (CO3Dv2).
    Isotropic,
    /// `ndc_norm_image_bounds`: x scaled by W/2, y by H/2 (CO3D v1, the dataclass default).
    NormImageBounds,
}

impl NdcFormat {
    /// Parse the annotation string (`"ndc_isotropic"` or `"ndc_norm_image_bounds"`).
    pub fn parse(s: &str) -> Result<Self, CoreError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "ndc_isotropic" => Ok(Self::Isotropic),
            "ndc_norm_image_bounds" => Ok(Self::NormImageBounds),
            other => Err(CoreError::Parse {
                what: "CO3D viewpoint.intrinsics_format",
                detail: format!(
                    "{other:?} is neither \"ndc_isotropic\" nor \"ndc_norm_image_bounds\""
                ),
            }),
        }
    }

    /// The NDC-to-pixel scale (sx, sy) for an image of `width x height` pixels.
    pub fn scale(self, width: usize, height: usize) -> (f64, f64) {
        let (hw, hh) = (width as f64 / 2.0, height as f64 / 2.0);
        match self {
            Self::Isotropic => (hw.min(hh), hw.min(hh)),
            Self::NormImageBounds => (hw, hh),
        }
    }
}

/// The canonical pose of a PyTorch3D camera with row-vector world-to-camera `r`, `t`.
pub fn world_from_cam(r: &Matrix3<f64>, t: &Vector3<f64>) -> Result<WorldFromCam, CoreError> {
    let d = CameraAxes::PyTorch3d.opencv_from_native();
    Ok(CamFromWorld::from_rt(&(d * r.transpose()), &(d * t))?.inverse())
}

/// The inverse of [`world_from_cam`]: PyTorch3D (R, T) of a canonical pose.
pub fn to_pytorch3d(pose: &WorldFromCam) -> (Matrix3<f64>, Vector3<f64>) {
    let w2c = pose.inverse();
    let d = CameraAxes::PyTorch3d.opencv_from_native(); // D = D^-1 = D^T
    ((d * w2c.rotation()).transpose(), d * w2c.translation())
}

/// OpenCV pixel-centre intrinsics of NDC `focal_length` and `principal_point` for an image of
/// `width x height` pixels (the size the annotation refers to: `image.size` = [H, W]).
pub fn intrinsics_from_ndc(
    format: NdcFormat,
    focal_length: [f64; 2],
    principal_point: [f64; 2],
    width: usize,
    height: usize,
) -> Result<Intrinsics, CoreError> {
    if width == 0 || height == 0 {
        return Err(CoreError::InvalidGeometry(format!("CO3D image size {width}x{height}")));
    }
    let (sx, sy) = format.scale(width, height);
    Intrinsics::new(
        focal_length[0] * sx,
        focal_length[1] * sy,
        width as f64 / 2.0 - principal_point[0] * sx - 0.5,
        height as f64 / 2.0 - principal_point[1] * sy - 0.5,
    )
}

/// The inverse of [`intrinsics_from_ndc`]: (focal_length, principal_point) in NDC.
pub fn ndc_from_intrinsics(
    format: NdcFormat,
    k: &Intrinsics,
    width: usize,
    height: usize,
) -> ([f64; 2], [f64; 2]) {
    let (sx, sy) = format.scale(width, height);
    (
        [k.fx / sx, k.fy / sy],
        [(width as f64 / 2.0 - 0.5 - k.cx) / sx, (height as f64 / 2.0 - 0.5 - k.cy) / sy],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn hand_worked_co3d_camera() {
        // R = I, T = (0, 0, 5), f_ndc = 2, p_ndc = (0.1, 0), isotropic, image 400x300.
        // s = 150, f = 300 px, PyTorch3D screen cx = 200 - 0.1*150 = 185 (corner origin),
        // OpenCV cx = 184.5, cy = 150 - 0.5 = 149.5.
        let k =
            intrinsics_from_ndc(NdcFormat::Isotropic, [2.0, 2.0], [0.1, 0.0], 400, 300).unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (300.0, 300.0, 184.5, 149.5));
        let pose = world_from_cam(&Matrix3::identity(), &Vector3::new(0.0, 0.0, 5.0)).unwrap();
        // World (1, 0, 0): PyTorch3D camera (1, 0, 5), NDC x = 2 * 1/5 + 0.1 = 0.5 (+X left),
        // screen x = 200 - 0.5 * 150 = 125 from the left edge -> pixel centre 124.5.
        // OpenCV: camera (-1, 0, 5), u = 300 * (-0.2) + 184.5 = 124.5.
        let cam = pose.inverse().apply(&Point3::new(1.0, 0.0, 0.0));
        assert!((cam - Point3::new(-1.0, 0.0, 5.0)).norm() < 1e-15);
        let uv = k.project(&cam).unwrap();
        assert!((uv.x - 124.5).abs() < 1e-12 && (uv.y - 149.5).abs() < 1e-12);
    }

    #[test]
    fn norm_image_bounds_scales_per_axis() {
        // 400x300, f_ndc = (1.5, 2), p = (0, -0.2): fx = 1.5*200 = 300, fy = 2*150 = 300,
        // cx = 200 - 0 - 0.5 = 199.5, cy = 150 + 0.2*150 - 0.5 = 179.5.
        let k = intrinsics_from_ndc(NdcFormat::NormImageBounds, [1.5, 2.0], [0.0, -0.2], 400, 300)
            .unwrap();
        assert!((k.fx - 300.0).abs() < 1e-12 && (k.fy - 300.0).abs() < 1e-12);
        assert!((k.cx - 199.5).abs() < 1e-12 && (k.cy - 179.5).abs() < 1e-12);
        assert_eq!(NdcFormat::parse("ndc_norm_image_bounds").unwrap(), NdcFormat::NormImageBounds);
        assert!(NdcFormat::parse("screen").is_err());
    }

    #[test]
    fn rotated_pose_matches_row_vector_formula() {
        // R = 90 deg about y as stored (row-vector convention), T = (0.5, -1, 4).
        let r = Matrix3::new(0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
        let t = Vector3::new(0.5, -1.0, 4.0);
        let pose = world_from_cam(&r, &t).unwrap();
        let xw = Vector3::new(0.3, 0.7, -0.2);
        // Row-vector PyTorch3D camera point, then flip x and y to OpenCV.
        let p3d = (xw.transpose() * r).transpose() + t;
        let expect = Point3::new(-p3d.x, -p3d.y, p3d.z);
        let got = pose.inverse().apply(&Point3::from(xw));
        assert!((got - expect).norm() < 1e-14);
        let (r2, t2) = to_pytorch3d(&pose);
        assert!((r2 - r).abs().max() < 1e-14 && (t2 - t).norm() < 1e-14);
    }
}
