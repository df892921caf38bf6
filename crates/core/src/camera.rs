//! Pinhole intrinsics in the OpenCV pixel-centre convention.
//!
//! The centre of the top-left pixel is (0, 0); pixel (u, v) covers
//! [u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]. Skew is zero. A camera-frame point
//! (x, y, z) with z > 0 projects to (fx x / z + cx, fy y / z + cy).
//!
//! Resizing by a factor s maps a pixel-centre coordinate u to (u + 0.5) s - 0.5
//! (pixel edges scale, centres follow), so `cx' = (cx + 0.5) s - 0.5` and `fx' = fx s`.
//! Cropping at integer offset (x0, y0) maps u to u - x0.

use nalgebra::{Matrix3, Point2, Point3};
use serde::{Deserialize, Serialize};

use crate::CoreError;

/// Pinhole intrinsics (pixels, pixel-centre convention, zero skew).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (pixel-centre convention).
    pub cx: f64,
    /// Principal point y, pixels (pixel-centre convention).
    pub cy: f64,
}

impl Intrinsics {
    /// Checked constructor: all values finite, focal lengths positive.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, CoreError> {
        let k = Self { fx, fy, cx, cy };
        k.validate()?;
        Ok(k)
    }

    /// Check that all values are finite and the focal lengths positive.
    pub fn validate(&self) -> Result<(), CoreError> {
        if ![self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite()) {
            return Err(CoreError::InvalidIntrinsics(format!("non-finite value in {self:?}")));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CoreError::InvalidIntrinsics(format!(
                "focal lengths must be positive, got fx={} fy={}",
                self.fx, self.fy
            )));
        }
        Ok(())
    }

    /// Build from a 3x3 matrix `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`; rejects skew.
    pub fn from_matrix(m: &Matrix3<f64>) -> Result<Self, CoreError> {
        let tol = 1e-9 * m[(0, 0)].abs().max(1.0);
        if m[(0, 1)].abs() > tol
            || m[(1, 0)].abs() > tol
            || m[(2, 0)].abs() > tol
            || m[(2, 1)].abs() > tol
            || (m[(2, 2)] - 1.0).abs() > 1e-9
        {
            return Err(CoreError::InvalidIntrinsics(format!(
                "not a zero-skew pinhole matrix: {m:?}"
            )));
        }
        Self::new(m[(0, 0)], m[(1, 1)], m[(0, 2)], m[(1, 2)])
    }

    /// The 3x3 camera matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Project a camera-frame point. `None` when z <= 0 or the result is not finite.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 0.0 || !p.z.is_finite() {
            return None;
        }
        let u = self.fx * p.x / p.z + self.cx;
        let v = self.fy * p.y / p.z + self.cy;
        (u.is_finite() && v.is_finite()).then(|| Point2::new(u, v))
    }

    /// Unproject pixel (u, v) at z-depth `z` into the camera frame.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }

    /// Intrinsics after cropping the image at integer-or-not offset (x0, y0)
    /// (the new image's pixel (0, 0) is the old pixel (x0, y0)).
    pub fn cropped(&self, x0: f64, y0: f64) -> Self {
        Self { fx: self.fx, fy: self.fy, cx: self.cx - x0, cy: self.cy - y0 }
    }

    /// Intrinsics after resizing the image by factors (sx, sy) = (new / old) size,
    /// pixel-centre convention: u' = (u + 0.5) s - 0.5.
    pub fn scaled(&self, sx: f64, sy: f64) -> Self {
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_unproject_hand_example() {
        let k = Intrinsics::new(500.0, 400.0, 320.0, 240.0).unwrap();
        let p = k.unproject(420.0, 140.0, 2.0);
        assert!((p.x - 0.4).abs() < 1e-12 && (p.y + 0.5).abs() < 1e-12 && p.z == 2.0);
        let q = k.project(&p).unwrap();
        assert!((q.x - 420.0).abs() < 1e-12 && (q.y - 140.0).abs() < 1e-12);
        assert!(k.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn scale_keeps_pixel_edges() {
        // Halving a 4-pixel-wide image: old edge 0 maps to new edge 0, old centre 1.5 (between
        // pixels 1 and 2, the image centre) maps to the new image centre 0.5.
        let k = Intrinsics::new(10.0, 10.0, 1.5, 1.5).unwrap().scaled(0.5, 0.5);
        assert_eq!(k.cx, 0.5);
        assert_eq!(k.fx, 5.0);
    }

    #[test]
    fn rejects_bad_values() {
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0).is_err());
        assert!(Intrinsics::new(f64::NAN, 1.0, 0.0, 0.0).is_err());
    }
}
