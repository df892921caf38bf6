//! The OpenCV radial-tangential model (COLMAP `OPENCV`: `k1, k2, p1, p2`) of the ScanNet++
//! iPhone and its undistorted pinhole camera, chosen as DUSt3R's `preprocess_scannetpp.py`
//! does with `cv2.getOptimalNewCameraMatrix(K, D, (W, H), alpha = 1, (W, H),
//! centerPrincipalPoint = True)` (see [`super`] for the model and the rule).

use geloc_core::Intrinsics;

use super::{SourceRegion, UndistortError, UndistortMap};

/// Iterations of OpenCV's `undistortPoints` (its default `TermCriteria(MAX_ITER, 5, 0.01)`).
pub const OPENCV_UNDISTORT_ITERS: usize = 5;
/// Points per side of OpenCV's `getUndistortRectangles` grid.
const GRID_N: usize = 9;

/// An OpenCV radial-tangential camera in the pixel-centre convention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadTan {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixel-centre convention.
    pub cx: f64,
    /// Principal point y, pixel-centre convention.
    pub cy: f64,
    /// `k1 k2 p1 p2`.
    pub k: [f64; 4],
}

impl RadTan {
    /// Checks that the parameters are finite and the focal lengths positive.
    pub fn validate(&self) -> Result<(), UndistortError> {
        let all = [self.fx, self.fy, self.cx, self.cy, self.k[0], self.k[1], self.k[2], self.k[3]];
        if all.iter().any(|v| !v.is_finite()) || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(UndistortError::BadCamera(format!("OPENCV parameters {all:?}")));
        }
        Ok(())
    }

    /// Distorted normalised coordinates of the undistorted normalised `(x, y)`.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2] = self.k;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * k2);
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Determinant of the Jacobian of [`RadTan::distort`] at `(x, y)` (the map folds over
    /// where it is not positive).
    pub fn jacobian_det(&self, x: f64, y: f64) -> f64 {
        let [k1, k2, p1, p2] = self.k;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * k2);
        // d radial / dx = x g, d radial / dy = y g.
        let g = 2.0 * k1 + 4.0 * k2 * r2;
        let j11 = radial + x * x * g + 2.0 * p1 * y + 6.0 * p2 * x;
        let j12 = x * y * g + 2.0 * p1 * x + 2.0 * p2 * y;
        let j21 = x * y * g + 2.0 * p1 * x + 2.0 * p2 * y;
        let j22 = radial + y * y * g + 6.0 * p1 * y + 2.0 * p2 * x;
        j11 * j22 - j12 * j21
    }

    /// Pixel of the normalised pinhole coordinates `(a, b) = (x / z, y / z)`.
    pub fn project_normalized(&self, a: f64, b: f64) -> (f64, f64) {
        let (xd, yd) = self.distort(a, b);
        (self.fx * xd + self.cx, self.fy * yd + self.cy)
    }

    /// Undistorted pixel (in this camera's K) of distorted pixel `(u, v)` as OpenCV's
    /// `undistortPoints(..., P = K)` computes it: [`OPENCV_UNDISTORT_ITERS`] fixed-point
    /// iterations `x = (x0 - delta(x)) / radial(x)`, stopping early (with the distorted
    /// coordinates) where the radial factor turns negative, as OpenCV does.
    pub fn opencv_undistort_pixel(&self, u: f64, v: f64) -> (f64, f64) {
        let [k1, k2, p1, p2] = self.k;
        let (x0, y0) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let (mut x, mut y) = (x0, y0);
        for _ in 0..OPENCV_UNDISTORT_ITERS {
            let r2 = x * x + y * y;
            let icdist = 1.0 / (1.0 + (k2 * r2 + k1) * r2);
            if icdist < 0.0 {
                (x, y) = (x0, y0);
                break;
            }
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (x0 - dx) * icdist;
            y = (y0 - dy) * icdist;
        }
        (self.fx * x + self.cx, self.fy * y + self.cy)
    }
}

/// OpenCV's `getOptimalNewCameraMatrix(alpha = 1, centerPrincipalPoint = true)` of `cam` for
/// a `width x height` image (module docs of [`super`]), not yet checked to be invertible.
fn new_camera(cam: &RadTan, width: usize, height: usize) -> Result<Intrinsics, UndistortError> {
    cam.validate()?;
    if width < 2 || height < 2 {
        return Err(UndistortError::BadCamera(format!("image {width}x{height} too small")));
    }
    let (w, h) = (width as f64, height as f64);
    let (step_x, step_y) = ((w - 1.0) / (GRID_N - 1) as f64, (h - 1.0) / (GRID_N - 1) as f64);
    // OpenCV's outer rectangle of the undistorted border (alpha = 1 needs only that one).
    let (mut ox0, mut ox1, mut oy0, mut oy1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let last = GRID_N - 1;
    for gy in 0..GRID_N {
        for gx in 0..GRID_N {
            let border = gx == 0 || gx == last || gy == 0 || gy == last;
            let corner = (gx == 0 || gx == last) && (gy == 0 || gy == last);
            if !border || corner {
                continue;
            }
            let (px, py) = cam.opencv_undistort_pixel(gx as f64 * step_x, gy as f64 * step_y);
            if !(px.is_finite() && py.is_finite()) {
                return Err(UndistortError::BadCamera(format!(
                    "border point ({}, {}) has no undistorted position",
                    gx as f64 * step_x,
                    gy as f64 * step_y
                )));
            }
            (ox0, ox1, oy0, oy1) = (ox0.min(px), ox1.max(px), oy0.min(py), oy1.max(py));
        }
    }
    let (ncx, ncy) = ((w - 1.0) * 0.5, (h - 1.0) * 0.5);
    let s = (ncx / (cam.cx - ox0))
        .min(ncy / (cam.cy - oy0))
        .min(ncx / (ox1 - cam.cx))
        .min(ncy / (oy1 - cam.cy));
    if !(s.is_finite() && s > 0.0) {
        return Err(UndistortError::BadCamera(format!(
            "OPENCV distortion {:?}: no positive scale of the undistorted image ({s})",
            cam.k
        )));
    }
    let k = Intrinsics::new(cam.fx * s, cam.fy * s, ncx, ncy)
        .map_err(|e| UndistortError::BadCamera(e.to_string()))?;
    Ok(k)
}

/// The pinhole camera a `width x height` image of `cam` is undistorted to: OpenCV's
/// `getOptimalNewCameraMatrix(alpha = 1, centerPrincipalPoint = true)` (module docs of
/// [`super`]), then checked to be invertible over the output image: the Jacobian of the
/// distortion must be positive at every output pixel whose source lies inside the image
/// (otherwise the lens model folds over and one source pixel would show twice).
pub fn pinhole_for_radtan(
    cam: &RadTan,
    width: usize,
    height: usize,
) -> Result<Intrinsics, UndistortError> {
    pinhole_and_map_for_radtan(cam, width, height).map(|(k, _)| k)
}

/// [`pinhole_for_radtan`] and the [`UndistortMap`] of that camera, in one pass over the
/// pixels (the invertibility check and the map share each pixel's projection).
pub fn pinhole_and_map_for_radtan(
    cam: &RadTan,
    width: usize,
    height: usize,
) -> Result<(Intrinsics, UndistortMap), UndistortError> {
    let k = new_camera(cam, width, height)?;
    let (wm, hm) = ((width as f64) - 1.0, (height as f64) - 1.0);
    let (mut v, mut fold) = (0usize, None);
    let map = UndistortMap::from_normalized_rows(
        &k,
        width,
        height,
        SourceRegion::Closed,
        |b, cols, out| {
            // The row's positions, then whether any position inside the image folds over: two
            // branch-free loops (vectorised on the wide paths, the same bits on every path).
            geloc_core::simd::dispatch(
                #[inline(always)]
                || {
                    for (o, &a) in out.iter_mut().zip(cols) {
                        *o = cam.project_normalized(a, b);
                    }
                },
            );
            if fold.is_none() {
                let folds = |a: f64, (sx, sy): (f64, f64)| {
                    let det = cam.jacobian_det(a, b);
                    let inside = (0.0..=wm).contains(&sx) & (0.0..=hm).contains(&sy);
                    (inside & (det.is_nan() | (det <= 0.0)), det)
                };
                let any = geloc_core::simd::dispatch(
                    #[inline(always)]
                    || cols.iter().zip(out.iter()).fold(false, |acc, (&a, &p)| acc | folds(a, p).0),
                );
                if any {
                    fold = cols.iter().zip(out.iter()).enumerate().find_map(|(u, (&a, &p))| {
                        let (bad, det) = folds(a, p);
                        bad.then_some((u, v, det))
                    });
                }
            }
            v += 1;
        },
    );
    if let Some((u, v, det)) = fold {
        return Err(UndistortError::BadCamera(format!(
            "OPENCV distortion {:?} is not invertible: it folds over at output pixel \
             ({u}, {v}) (Jacobian determinant {det:.3e})",
            cam.k
        )));
    }
    Ok((k, map))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> RadTan {
        RadTan { fx: 200.0, fy: 201.0, cx: 160.2, cy: 119.7, k: [-0.12, 0.04, 0.0015, -0.001] }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = cam();
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.7, 0.5), (0.9, 0.8)] {
            let e = 1e-6;
            let (ax, ay) = c.distort(x + e, y);
            let (bx, by) = c.distort(x - e, y);
            let (cx, cy) = c.distort(x, y + e);
            let (dx, dy) = c.distort(x, y - e);
            let j = [(ax - bx) / (2.0 * e), (cx - dx) / (2.0 * e), (ay - by) / (2.0 * e)];
            let det = j[0] * ((cy - dy) / (2.0 * e)) - j[1] * j[2];
            assert!((det - c.jacobian_det(x, y)).abs() < 1e-6, "{det} {}", c.jacobian_det(x, y));
        }
    }

    #[test]
    fn new_camera_keeps_the_whole_source_and_rejects_bad_models() {
        let c = cam();
        let k = pinhole_for_radtan(&c, 320, 240).unwrap();
        assert_eq!((k.cx, k.cy), (159.5, 119.5));
        assert!((k.fx / k.fy - c.fx / c.fy).abs() < 1e-12);
        // alpha = 1: every source border point lands inside the output image.
        for &(u, v) in &[(0.0, 120.0), (319.0, 120.0), (160.0, 0.0), (160.0, 239.0)] {
            let (a, b) = ((u - c.cx) / c.fx, (v - c.cy) / c.fy);
            let (mut x, mut y) = (a, b);
            for _ in 0..50 {
                let (dx, dy) = c.distort(x, y);
                (x, y) = (x - (dx - a), y - (dy - b));
            }
            let (ou, ov) = (k.fx * x + k.cx, k.fy * y + k.cy);
            assert!((-0.5..=319.5).contains(&ou) && (-0.5..=239.5).contains(&ov), "{ou} {ov}");
        }
        let mut nan = c;
        nan.k[1] = f64::NAN;
        assert!(pinhole_for_radtan(&nan, 320, 240).is_err());
        // Strong barrel distortion whose radial factor turns back inside the image.
        let fold = RadTan { k: [-0.9, 0.0, 0.0, 0.0], ..c };
        let e = pinhole_for_radtan(&fold, 320, 240).unwrap_err().to_string();
        assert!(e.contains("not invertible") || e.contains("no positive scale"), "{e}");
    }

    #[test]
    fn a_fold_is_reported_at_its_first_pixel() {
        // The row-wise check finds the pixel a plain row-major scan finds first.
        let fold = RadTan { k: [-0.9, 0.0, 0.0, 0.0], ..cam() };
        let (w, h) = (320, 240);
        let k = new_camera(&fold, w, h).expect("a pinhole for the folding camera");
        let (wm, hm) = ((w - 1) as f64, (h - 1) as f64);
        let first = (0..h)
            .flat_map(|v| (0..w).map(move |u| (u, v)))
            .find(|&(u, v)| {
                let (a, b) = ((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy);
                let (sx, sy) = fold.project_normalized(a, b);
                let det = fold.jacobian_det(a, b);
                (0.0..=wm).contains(&sx) && (0.0..=hm).contains(&sy) && (det.is_nan() || det <= 0.0)
            })
            .expect("the camera folds inside the image");
        let e = pinhole_and_map_for_radtan(&fold, w, h).expect_err("refused").to_string();
        assert!(e.contains(&format!("output pixel ({}, {})", first.0, first.1)), "{e} {first:?}");
    }
}
