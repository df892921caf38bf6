//! Undistortion of OpenCV-model images to a pinhole camera, as the ScanNet++ toolkit
//! (`dslr/undistort.py`) and DUSt3R (`preprocess_scannetpp.py`) do it, with the half-pixel
//! slips of the latter fixed. Two lens models ([`Lens`]), one resampling map
//! ([`UndistortMap`]); geometry in f64.
//!
//! **Fisheye** ([`Fisheye`], COLMAP `OPENCV_FISHEYE`, the ScanNet++ DSLR; OpenCV
//! `cv::fisheye`, equidistant with a polynomial): a camera-frame point `(x, y, z)` has
//! `a = x / z`, `b = y / z`, `r = sqrt(a^2 + b^2)`, `theta = atan(r)`,
//! `theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)` and pixel
//! `u = fx (theta_d / r) a + cx`, `v = fy (theta_d / r) b + cy` (pixel-centre convention:
//! the adapter converts COLMAP's pixel-edge `cx, cy` by -0.5 first, as DUSt3R's
//! `colmap_to_opencv_intrinsics` does). The inverse solves `theta` by Newton's method.
//! Target pinhole K ([`pinhole_for_fisheye`]): the focal length of OpenCV's
//! `fisheye::estimateNewCameraMatrixForUndistortRectify(K, D, (W, H), I, balance = 0)`
//! (the edge midpoints `(W/2, 0), (W, H/2), (W/2, H), (0, H/2)` (integer halves, as OpenCV)
//! are undistorted, and the largest of the four focal lengths that map them to the image
//! border is taken, i.e. the undistorted image is cropped to the inside of the fisheye
//! image), `fx = f`, `fy = f / (fx0 / fy0)`. The principal point is the image centre in the
//! pixel-centre convention, `((W - 1) / 2, (H - 1) / 2)`. DUSt3R and the official toolkit
//! force `(W / 2, H / 2)` instead (scannetpp issue #51), half a pixel off the centre in this
//! convention; any principal point is geometrically correct as long as the image is resampled
//! with the K that is delivered, which is what happens here.
//!
//! **Radial-tangential** ([`RadTan`], COLMAP `OPENCV`, the ScanNet++ iPhone): undistorted
//! normalised `(x, y)`, `r2 = x^2 + y^2`, go to
//! `xd = x (1 + k1 r2 + k2 r2^2) + 2 p1 x y + p2 (r2 + 2 x^2)`,
//! `yd = y (1 + k1 r2 + k2 r2^2) + p1 (r2 + 2 y^2) + 2 p2 x y`, pixel `fx xd + cx`. Target
//! pinhole K ([`pinhole_for_radtan`]) as DUSt3R's
//! `cv2.getOptimalNewCameraMatrix(K, D, (W, H), alpha = 1, (W, H), centerPrincipalPoint =
//! True)` (OpenCV 4.x `calibration_base.cpp`): the 28 border points of a 9 x 9 grid over
//! `[0, W-1] x [0, H-1]` (corners skipped) are undistorted with `undistortPoints(P = K)`,
//! i.e. five fixed-point iterations `x <- (x0 - delta(x)) / radial(x)` (OpenCV's default
//! criteria, not iterated to convergence, reproduced as is); with their bounding box
//! `[ox0, ox1] x [oy0, oy1]`, `c' = ((W-1)/2, (H-1)/2)` and
//! `s = min(c'x / (cx - ox0), c'y / (cy - oy0), c'x / (ox1 - cx), c'y / (oy1 - cy))`
//! (alpha = 1: the whole source field of view is kept), `K' = (s fx, s fy, c'x, c'y)` in
//! the pixel-centre convention (DUSt3R stores it +0.5, COLMAP convention). A model that
//! folds over inside the image (Jacobian determinant <= 0 at an output pixel whose source is
//! in the image) or gives no positive `s` is rejected ([`UndistortError::BadCamera`]).
//!
//! **Resampling** ([`UndistortMap`]): each output pixel centre `(u, v)` is unprojected with the
//! pinhole K, projected with the lens model to a source position `(sx, sy)` (OpenCV's
//! `initUndistortRectifyMap`), and
//! * RGB ([`UndistortMap::remap_u8`]) is sampled bilinearly in f64 (taps `floor`, `floor + 1`,
//!   weights from the fractional parts; OpenCV quantises the position to 1/32 px, this does
//!   not). Positions outside `[0, W-1] x [0, H-1]` give RGB 0 (OpenCV's `BORDER_CONSTANT`, as
//!   the official toolkit; DUSt3R's iPhone path reflects the image into that border
//!   (`BORDER_REFLECT_101`) with a valid mask there, which is not copied);
//! * depth and the iPhone masks ([`UndistortMap::remap_nearest`]) take the source pixel
//!   `(round(sx), round(sy))` and 0 outside: depth is never interpolated (across an edge a
//!   blend is a surface that does not exist), and the mask of a depth pixel is the mask of the
//!   pixel its depth came from;
//! * DSLR masks ([`UndistortMap::remap_mask`], 255 = valid, 0 = anonymised) are resampled
//!   bilinearly, rounded to the nearest integer (OpenCV's `saturate_cast`), and every value
//!   below 255 becomes 0 (toolkit: "valid: 255, invalid: 0"), so a pixel is valid only when
//!   the anonymised taps carry less than 1/510 of the weight (the depth is rendered at the
//!   exact pinhole pixel there, not resampled).
//!
//! The output has the input's size.

mod fisheye;
mod radtan;

pub use fisheye::{pinhole_for_fisheye, Fisheye};
pub use radtan::{pinhole_for_radtan, RadTan, OPENCV_UNDISTORT_ITERS};

use geloc_core::Intrinsics;

/// Errors of the undistortion set-up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UndistortError {
    /// Parameters that give no usable camera (non-finite, or a model that is not invertible).
    #[error("distorted camera: {0}")]
    BadCamera(String),
    /// Image buffers whose size does not match.
    #[error("buffer of {got} values, expected {expected} for the image size")]
    BufferSize {
        /// Values given.
        got: usize,
        /// Values expected.
        expected: usize,
    },
}

/// A distorted camera of one of the supported OpenCV lens models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lens<'a> {
    /// `cv::fisheye` (COLMAP `OPENCV_FISHEYE`).
    Fisheye(&'a Fisheye),
    /// Radial-tangential `k1 k2 p1 p2` (COLMAP `OPENCV`).
    RadTan(&'a RadTan),
}

impl<'a> From<&'a Fisheye> for Lens<'a> {
    fn from(f: &'a Fisheye) -> Self {
        Lens::Fisheye(f)
    }
}

impl<'a> From<&'a RadTan> for Lens<'a> {
    fn from(r: &'a RadTan) -> Self {
        Lens::RadTan(r)
    }
}

impl Lens<'_> {
    /// Source pixel of the normalised pinhole coordinates `(a, b)`.
    pub fn project_normalized(&self, a: f64, b: f64) -> (f64, f64) {
        match self {
            Lens::Fisheye(f) => f.project_normalized(a, b),
            Lens::RadTan(r) => r.project_normalized(a, b),
        }
    }

    /// The pinhole camera a `width x height` image of this lens is undistorted to (the rule
    /// of its model, module docs).
    pub fn pinhole(&self, width: usize, height: usize) -> Result<Intrinsics, UndistortError> {
        match self {
            Lens::Fisheye(f) => pinhole_for_fisheye(f, width, height),
            Lens::RadTan(r) => pinhole_for_radtan(r, width, height),
        }
    }
}

/// Per output pixel, the source position in the distorted image (NaN when outside it).
#[derive(Debug, Clone)]
pub struct UndistortMap {
    /// Output (and source) width.
    pub width: usize,
    /// Output (and source) height.
    pub height: usize,
    /// `(sx, sy)` per output pixel, row-major.
    pub src: Vec<[f64; 2]>,
}

impl UndistortMap {
    /// The map from pinhole `k` (output) pixels to `lens` (source) pixels, both
    /// `width x height`.
    pub fn new<'a>(lens: impl Into<Lens<'a>>, k: &Intrinsics, width: usize, height: usize) -> Self {
        let lens = lens.into();
        let (wm, hm) = ((width as f64) - 1.0, (height as f64) - 1.0);
        let mut src = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let (a, b) = ((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy);
                let (sx, sy) = lens.project_normalized(a, b);
                let inside = (0.0..=wm).contains(&sx) && (0.0..=hm).contains(&sy);
                src.push(if inside { [sx, sy] } else { [f64::NAN; 2] });
            }
        }
        Self { width, height, src }
    }

    /// Bilinear taps and weights of output pixel `i`, `None` outside the source.
    fn taps(&self, i: usize) -> Option<[(usize, f64); 4]> {
        let [sx, sy] = *self.src.get(i)?;
        if sx.is_nan() || sy.is_nan() {
            return None;
        }
        let (x0, y0) = (sx.floor(), sy.floor());
        let (fx, fy) = (sx - x0, sy - y0);
        let (x0, y0) = (x0 as usize, y0 as usize);
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let w = self.width;
        Some([
            (y0 * w + x0, (1.0 - fx) * (1.0 - fy)),
            (y0 * w + x1, fx * (1.0 - fy)),
            (y1 * w + x0, (1.0 - fx) * fy),
            (y1 * w + x1, fx * fy),
        ])
    }

    /// Resamples an interleaved 8-bit image with `channels` channels.
    pub fn remap_u8(&self, src: &[u8], channels: usize) -> Result<Vec<u8>, UndistortError> {
        let expected = self.width * self.height * channels;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        let mut out = vec![0u8; expected];
        for (i, px) in out.chunks_exact_mut(channels).enumerate() {
            let Some(taps) = self.taps(i) else { continue };
            for (c, o) in px.iter_mut().enumerate() {
                let v: f64 =
                    taps.iter().map(|&(j, wt)| wt * f64::from(src[j * channels + c])).sum();
                *o = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        Ok(out)
    }

    /// Resamples an anonymisation mask: 255 where valid, 0 where any anonymised weight
    /// survives the rounding, and 0 outside the source image.
    pub fn remap_mask(&self, mask: &[u8]) -> Result<Vec<u8>, UndistortError> {
        let mut m = self.remap_u8(mask, 1)?;
        for (i, v) in m.iter_mut().enumerate() {
            if *v < 255 || self.taps(i).is_none() {
                *v = 0;
            }
        }
        Ok(m)
    }

    /// An all-valid mask pushed through the map (0 only outside the source image).
    pub fn coverage_mask(&self) -> Vec<u8> {
        (0..self.width * self.height)
            .map(|i| if self.taps(i).is_some() { 255 } else { 0 })
            .collect()
    }

    /// Source pixel of output pixel `i` by nearest neighbour (`round`), `None` outside.
    fn nearest(&self, i: usize) -> Option<usize> {
        let [sx, sy] = *self.src.get(i)?;
        if sx.is_nan() || sy.is_nan() {
            return None;
        }
        let (x, y) = (sx.round() as usize, sy.round() as usize);
        Some(y.min(self.height - 1) * self.width + x.min(self.width - 1))
    }

    /// Resamples per-pixel values by nearest neighbour (`round` of the source position; no
    /// value is ever interpolated, so depth never blends across an edge); `outside` where the
    /// source position is outside the image.
    pub fn remap_nearest<T: Copy>(&self, src: &[T], outside: T) -> Result<Vec<T>, UndistortError> {
        let expected = self.width * self.height;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        Ok((0..expected).map(|i| self.nearest(i).map_or(outside, |j| src[j])).collect())
    }
}
