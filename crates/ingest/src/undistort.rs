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
//! * RGB ([`UndistortMap::remap_u8`]) is sampled bilinearly in fixed point: taps `floor`,
//!   `floor + 1`, the fractional parts of the position rounded to [`FRAC_BITS`] = 11 bits
//!   (1/2048 px, half up; OpenCV's `remap` rounds to 1/32 px), integer weights
//!   `(S - qx)(S - qy), qx (S - qy), (S - qx) qy, qx qy` (`S = 2048`, summing to `S^2`
//!   exactly), the weighted sum rounded half up to 8 bits. This equals the f64 bilinear
//!   value rounded to 8 bits except where that value lies within ~0.1 of a half level (a
//!   position error of at most 1/4096 px), and it is an order of magnitude cheaper.
//!   Positions outside `[0, W-1] x [0, H-1]` give RGB 0 (OpenCV's `BORDER_CONSTANT`, as
//!   the official toolkit; DUSt3R's iPhone path reflects the image into that border
//!   (`BORDER_REFLECT_101`) with a valid mask there, which is not copied);
//! * depth and the iPhone masks ([`UndistortMap::remap_nearest`]) take the source pixel
//!   `(round(sx), round(sy))` and 0 outside: depth is never interpolated (across an edge a
//!   blend is a surface that does not exist), and the mask of a depth pixel is the mask of the
//!   pixel its depth came from;
//! * DSLR masks ([`UndistortMap::remap_mask`], 255 = valid, 0 = anonymised) are resampled
//!   bilinearly as RGB and every value below 255 becomes 0 (toolkit: "valid: 255, invalid:
//!   0"), so a pixel is valid only when the anonymised taps carry at most 1/510 of the
//!   (integer) weight (the depth is rendered at the exact pinhole pixel there, not resampled).
//!
//! The map is built once per camera ([`UndistortMap::new`], or
//! [`UndistortMap::from_normalized`] for another lens model and border rule) and holds 12
//! bytes per pixel: the top-left tap and the position's fractional parts in 1/4096 px
//! (truncated), from which both the bilinear weights (rounded to 1/2048) and the exact
//! nearest pixel (`frac >= 1/2` is exact at that resolution) follow.
//!
//! The output has the input's size.

mod fisheye;
mod radtan;

pub use fisheye::{pinhole_for_fisheye, Fisheye};
pub use radtan::{pinhole_and_map_for_radtan, pinhole_for_radtan, RadTan, OPENCV_UNDISTORT_ITERS};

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

/// Bits of the bilinear weights' fractional positions (1/2048 px).
pub const FRAC_BITS: u32 = 11;
/// The map stores fractional positions with one more bit (1/4096 px, truncated), so that
/// `frac >= 1/2` (nearest neighbour) is exact and the bilinear fraction is its half-up round.
const STORE_SCALE: f64 = (1u32 << (FRAC_BITS + 1)) as f64;
/// `1 << FRAC_BITS`.
const ONE: u32 = 1 << FRAC_BITS;
/// Rounding term of the weighted sum (weights sum to `ONE^2`).
const HALF_SUM: u32 = 1 << (2 * FRAC_BITS - 1);

/// Which source positions count as inside the distorted image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceRegion {
    /// `[0, W-1] x [0, H-1]`: the taps past the last column / row get weight 0 (ScanNet++,
    /// OpenCV's `BORDER_CONSTANT` with the border pixels' own values).
    Closed,
    /// `[0, W-1) x [0, H-1)`: both taps of each axis inside (Waymo).
    HalfOpen,
}

/// One output pixel's source: top-left tap `(x, y)` (`x == u32::MAX`: outside) and the
/// fractional parts of the position in 1/4096 px, truncated.
#[derive(Debug, Clone, Copy)]
struct Tap {
    x: u32,
    y: u32,
    fx: u16,
    fy: u16,
}

const OUTSIDE: Tap = Tap { x: u32::MAX, y: 0, fx: 0, fy: 0 };

/// Per output pixel, where it samples the distorted image (see the module docs).
#[derive(Debug, Clone)]
pub struct UndistortMap {
    /// Output (and source) width.
    pub width: usize,
    /// Output (and source) height.
    pub height: usize,
    taps: Vec<Tap>,
}

impl UndistortMap {
    /// The map from pinhole `k` (output) pixels to `lens` (source) pixels, both
    /// `width x height` ([`SourceRegion::Closed`]).
    pub fn new<'a>(lens: impl Into<Lens<'a>>, k: &Intrinsics, width: usize, height: usize) -> Self {
        let lens = lens.into();
        Self::from_normalized(k, width, height, SourceRegion::Closed, |a, b| {
            lens.project_normalized(a, b)
        })
    }

    /// The map of output pixel centres `(u, v)` of pinhole `k`, unprojected to normalised
    /// `(a, b) = ((u - cx) / fx, (v - cy) / fy)`, to the source positions `source(a, b)`
    /// (called once per pixel, in row-major order); positions outside `region` (or NaN)
    /// sample nothing.
    pub fn from_normalized(
        k: &Intrinsics,
        width: usize,
        height: usize,
        region: SourceRegion,
        mut source: impl FnMut(f64, f64) -> (f64, f64),
    ) -> Self {
        let (wm, hm) = ((width as f64) - 1.0, (height as f64) - 1.0);
        let inside = |s: f64, m: f64| match region {
            SourceRegion::Closed => (0.0..=m).contains(&s),
            SourceRegion::HalfOpen => (0.0..m).contains(&s),
        };
        // The normalised x of every column, computed once (the same operations per pixel).
        let cols: Vec<f64> = (0..width).map(|u| (u as f64 - k.cx) / k.fx).collect();
        let mut taps = Vec::with_capacity(width * height);
        for v in 0..height {
            let b = (v as f64 - k.cy) / k.fy;
            taps.extend(cols.iter().map(|&a| {
                let (sx, sy) = source(a, b);
                if !(inside(sx, wm) && inside(sy, hm)) {
                    return OUTSIDE;
                }
                // 0 <= s <= size - 1 here, so truncation is `floor` and the casts are exact;
                // `s - floor(s)` is exact and scaling by a power of two too.
                let (x0, y0) = (sx as i64, sy as i64);
                let frac = |s: f64, i: i64| ((s - i as f64) * STORE_SCALE) as u16;
                Tap { x: x0 as u32, y: y0 as u32, fx: frac(sx, x0), fy: frac(sy, y0) }
            }));
        }
        Self { width, height, taps }
    }

    /// Bilinear taps of output pixel `i` (`None` outside the source): the top-left source
    /// pixel, the offsets to the right and lower taps (0 where that tap's weight is 0, so no
    /// tap past the last column / row is read) and the integer weights of the four taps
    /// (top-left, top-right, bottom-left, bottom-right; they sum to `ONE^2`).
    #[inline(always)]
    fn bilinear(&self, i: usize) -> Option<(usize, usize, usize, [u32; 4])> {
        let t = *self.taps.get(i)?;
        if t.x == u32::MAX {
            return None;
        }
        // Half-up round of the 1/4096 fraction to 1/2048: 0..=ONE; ONE only for a fraction
        // above 1 - 1/4096, whose position is not on the last column / row.
        let (qx, qy) = ((u32::from(t.fx) + 1) >> 1, (u32::from(t.fy) + 1) >> 1);
        let dx = usize::from(qx != 0);
        let dy = if qy != 0 { self.width } else { 0 };
        let w = [(ONE - qx) * (ONE - qy), qx * (ONE - qy), (ONE - qx) * qy, qx * qy];
        Some((t.y as usize * self.width + t.x as usize, dx, dy, w))
    }

    /// Resamples an interleaved 8-bit image with `channels` channels.
    pub fn remap_u8(&self, src: &[u8], channels: usize) -> Result<Vec<u8>, UndistortError> {
        let expected = self.width * self.height * channels;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        let mut out = vec![0u8; expected];
        match channels {
            1 => self.remap_fixed::<1>(src, &mut out),
            3 => self.remap_fixed::<3>(src, &mut out),
            _ => {
                for (i, px) in out.chunks_exact_mut(channels).enumerate() {
                    let Some((j, dx, dy, wt)) = self.bilinear(i) else { continue };
                    let taps = [j, j + dx, j + dy, j + dy + dx];
                    for (c, o) in px.iter_mut().enumerate() {
                        let at = |t: usize| u32::from(src[taps[t] * channels + c]);
                        let v = wt[0] * at(0) + wt[1] * at(1) + wt[2] * at(2) + wt[3] * at(3);
                        *o = ((v + HALF_SUM) >> (2 * FRAC_BITS)) as u8;
                    }
                }
            }
        }
        Ok(out)
    }

    /// [`UndistortMap::remap_u8`] for a channel count known at compile time.
    fn remap_fixed<const C: usize>(&self, src: &[u8], out: &mut [u8]) {
        let px_at = |j: usize| -> Option<&[u8; C]> { src.get(j * C..j * C + C)?.try_into().ok() };
        for (i, px) in out.chunks_exact_mut(C).enumerate() {
            let Some((j, dx, dy, wt)) = self.bilinear(i) else { continue };
            let (Some(pa), Some(pb), Some(pc), Some(pd)) =
                (px_at(j), px_at(j + dx), px_at(j + dy), px_at(j + dy + dx))
            else {
                continue;
            };
            for (ch, o) in px.iter_mut().enumerate().take(C) {
                let v = wt[0] * u32::from(pa[ch])
                    + wt[1] * u32::from(pb[ch])
                    + wt[2] * u32::from(pc[ch])
                    + wt[3] * u32::from(pd[ch]);
                // At most 255 * ONE^2 + HALF_SUM < 2^31; the result is at most 255.
                *o = ((v + HALF_SUM) >> (2 * FRAC_BITS)) as u8;
            }
        }
    }

    /// Resamples an anonymisation mask: 255 where valid, 0 where any anonymised weight
    /// survives the rounding, and 0 outside the source image.
    pub fn remap_mask(&self, mask: &[u8]) -> Result<Vec<u8>, UndistortError> {
        let mut m = self.remap_u8(mask, 1)?;
        // Outside the source `remap_u8` leaves 0 already.
        for v in m.iter_mut() {
            if *v < 255 {
                *v = 0;
            }
        }
        Ok(m)
    }

    /// An all-valid mask pushed through the map (0 only outside the source image).
    pub fn coverage_mask(&self) -> Vec<u8> {
        self.taps.iter().map(|t| if t.x == u32::MAX { 0 } else { 255 }).collect()
    }

    /// Source pixel of output pixel `i` by nearest neighbour (`round` of the position, exact:
    /// the stored fraction is at least 1/2 exactly when the position's is), `None` outside.
    #[inline(always)]
    fn nearest(&self, i: usize) -> Option<usize> {
        let t = *self.taps.get(i)?;
        if t.x == u32::MAX {
            return None;
        }
        let half = 1u16 << FRAC_BITS;
        let x = (t.x as usize + usize::from(t.fx >= half)).min(self.width - 1);
        let y = (t.y as usize + usize::from(t.fy >= half)).min(self.height - 1);
        Some(y * self.width + x)
    }

    /// Resamples per-pixel values by nearest neighbour (`round` of the source position; no
    /// value is ever interpolated, so depth never blends across an edge); `outside` where the
    /// source position is outside the image.
    pub fn remap_nearest<T: Copy>(&self, src: &[T], outside: T) -> Result<Vec<T>, UndistortError> {
        let expected = self.width * self.height;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        Ok((0..expected)
            .map(|i| self.nearest(i).and_then(|j| src.get(j)).copied().unwrap_or(outside))
            .collect())
    }
}
