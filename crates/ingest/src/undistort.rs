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
//! bytes per pixel: the bilinear sample (top-left tap and the fractions rounded to 1/2048,
//! from the position's fractional parts in 1/4096 px, truncated) and the exact nearest pixel
//! (`frac >= 1/2` is exact at 1/4096 px), plus the runs of output pixels outside the source.
//! Resampling runs in blocks of 64 output pixels (images of at least 2 x 2): the taps of a
//! block (two pairs of adjacent source pixels per output pixel, all inside the image) are
//! copied into planes (two 32-bit words per pair for RGB, the mask's four taps in the bytes
//! of one word), and the weighted sums run over the planes in branch-free loops that the
//! compiler vectorises (AVX2 through `geloc_core::simd::dispatch`; integer arithmetic, so
//! the result does not depend on the path); then the outside runs are zeroed. [`UndistortMap::remap_rgb_and_mask`] resamples
//! an RGB image and its DSLR mask in the same pass. Smaller images take a checked per-tap
//! loop with the same arithmetic.
//!
//! The output has the input's size.

mod fisheye;
mod map;
mod radtan;
mod remap;
#[cfg(test)]
mod tests;

pub use fisheye::{pinhole_for_fisheye, Fisheye};
pub use map::UndistortMap;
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

/// Output pixels per block of the remap's block path ([`UndistortMap::remap_u8`]).
const BLOCK: usize = 64;
/// The map stores fractional positions with one more bit (1/4096 px, truncated), so that
/// `frac >= 1/2` (nearest neighbour) is exact and the bilinear fraction is its half-up round.
pub(crate) const STORE_SCALE: f64 = (1u32 << (FRAC_BITS + 1)) as f64;
/// `1 << FRAC_BITS`.
pub(crate) const ONE: u32 = 1 << FRAC_BITS;
/// Rounding term of the weighted sum (weights sum to `ONE^2`).
pub(crate) const HALF_SUM: u32 = 1 << (2 * FRAC_BITS - 1);

/// Which source positions count as inside the distorted image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceRegion {
    /// `[0, W-1] x [0, H-1]`: the taps past the last column / row get weight 0 (ScanNet++,
    /// OpenCV's `BORDER_CONSTANT` with the border pixels' own values).
    Closed,
    /// `[0, W-1) x [0, H-1)`: both taps of each axis inside (Waymo).
    HalfOpen,
}
