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

/// One output pixel's bilinear sample: the top-left tap `off` (a source pixel index) and the
/// fractions `qx, qy` in 1/2048 px (`0..=ONE`). A tap on the last column (row), whose
/// fraction is 0, is stored one column (row) to the left (up) with fraction `ONE`: the same
/// four integer weights on the same pixels, and all four taps are inside the image (when it
/// is at least 2 x 2), so sampling needs no per-pixel branch. Outside pixels hold tap 0 and
/// are zeroed afterwards from [`UndistortMap::outside`].
#[derive(Debug, Clone, Copy)]
struct Bilinear {
    off: u32,
    qx: u16,
    qy: u16,
}

/// `near` of a pixel outside the source image.
const NO_SOURCE: u32 = u32::MAX;

/// Per output pixel, where it samples the distorted image (see the module docs).
#[derive(Debug, Clone)]
pub struct UndistortMap {
    /// Output (and source) width.
    pub width: usize,
    /// Output (and source) height.
    pub height: usize,
    /// Bilinear sample per output pixel.
    bil: Vec<Bilinear>,
    /// Nearest source pixel per output pixel ([`NO_SOURCE`]: outside).
    near: Vec<u32>,
    /// Runs `start..end` of output pixels outside the source image, in order.
    outside: Vec<(u32, u32)>,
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
        let n = width * height;
        // Outside pixels keep these: tap 0 (zeroed afterwards) and no nearest pixel.
        let mut bil = vec![Bilinear { off: 0, qx: 0, qy: 0 }; n];
        let mut near = vec![NO_SOURCE; n];
        let mut outside: Vec<(u32, u32)> = Vec::new();
        let half = 1u16 << FRAC_BITS;
        // (Pixel indices are u32 and coordinates i32: a larger map samples nothing; the
        // callers' allocation limits are far below that.)
        let addressable = n < NO_SOURCE as usize && width.max(height) <= i32::MAX as usize;
        let rows = bil.chunks_exact_mut(width.max(1)).zip(near.chunks_exact_mut(width.max(1)));
        for (v, (brow, nrow)) in rows.enumerate() {
            let b = (v as f64 - k.cy) / k.fy;
            for (u, ((bo, no), &a)) in brow.iter_mut().zip(nrow.iter_mut()).zip(&cols).enumerate() {
                let (sx, sy) = source(a, b);
                if !(inside(sx, wm) && inside(sy, hm) && addressable) {
                    let i = (v * width + u) as u32;
                    match outside.last_mut() {
                        Some(run) if run.1 == i => run.1 = i + 1,
                        _ => outside.push((i, i + 1)),
                    }
                    continue;
                }
                // 0 <= s <= size - 1 here, so truncation is `floor` and the casts are exact;
                // `s - floor(s)` is exact and scaling by a power of two too.
                // (Through i32, cheaper than a saturating cast to usize: sizes are checked.)
                let (xi, yi) = (sx as i32, sy as i32);
                let frac = |s: f64, i: i32| ((s - f64::from(i)) * STORE_SCALE) as i32 as u16;
                let (fx, fy) = (frac(sx, xi), frac(sy, yi));
                let (x0, y0) = (xi as usize, yi as usize);
                // Nearest: `frac >= 1/2` is exact at 1/4096 px.
                let nx = (x0 + usize::from(fx >= half)).min(width - 1);
                let ny = (y0 + usize::from(fy >= half)).min(height - 1);
                *no = (ny * width + nx) as u32;
                // Half-up round of the 1/4096 fraction to 1/2048: 0..=ONE; ONE only for a
                // fraction above 1 - 1/4096, whose position is not on the last column / row.
                let (mut qx, mut qy) = ((fx as u32 + 1) >> 1, (fy as u32 + 1) >> 1);
                let (mut tx, mut ty) = (x0, y0);
                if tx + 1 == width && tx > 0 {
                    (tx, qx) = (tx - 1, ONE);
                }
                if ty + 1 == height && ty > 0 {
                    (ty, qy) = (ty - 1, ONE);
                }
                *bo = Bilinear { off: (ty * width + tx) as u32, qx: qx as u16, qy: qy as u16 };
            }
        }
        Self { width, height, bil, near, outside }
    }

    /// Sets the outside pixels of an output of `channels` values per pixel to 0.
    fn zero_outside<T: Copy + Default>(&self, out: &mut [T], channels: usize) {
        for &(s, e) in &self.outside {
            if let Some(run) = out.get_mut(s as usize * channels..e as usize * channels) {
                run.fill(T::default());
            }
        }
    }

    /// Bilinear taps of output pixel `b`, the general (checked) form: the top-left source
    /// pixel, the offsets to the right and lower taps (0 where that tap's weight is 0) and the
    /// integer weights of the four taps (top-left, top-right, bottom-left, bottom-right; they
    /// sum to `ONE^2`).
    #[inline(always)]
    fn taps(&self, b: Bilinear) -> (usize, usize, usize, [u32; 4]) {
        let (qx, qy) = (u32::from(b.qx), u32::from(b.qy));
        let dx = usize::from(qx != 0);
        let dy = if qy != 0 { self.width } else { 0 };
        (b.off as usize, dx, dy, weights(qx, qy))
    }

    /// Resamples an interleaved 8-bit image with `channels` channels.
    pub fn remap_u8(&self, src: &[u8], channels: usize) -> Result<Vec<u8>, UndistortError> {
        let expected = self.width * self.height * channels;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        let mut out = vec![0u8; expected];
        let fast = match channels {
            1 => self.remap_blocks::<1, false>(src, &mut out, &[], &mut []),
            3 => self.remap_blocks::<3, false>(src, &mut out, &[], &mut []),
            _ => false,
        };
        if !fast {
            self.remap_general(src, channels, &mut out);
        }
        self.zero_outside(&mut out, channels);
        Ok(out)
    }

    /// [`UndistortMap::remap_u8`] of an RGB image (3 channels) and
    /// [`UndistortMap::remap_mask`] of its mask in one pass over the map (the same result as
    /// the two calls).
    pub fn remap_rgb_and_mask(
        &self,
        rgb: &[u8],
        mask: &[u8],
    ) -> Result<(Vec<u8>, Vec<u8>), UndistortError> {
        let n = self.width * self.height;
        if rgb.len() != 3 * n {
            return Err(UndistortError::BufferSize { got: rgb.len(), expected: 3 * n });
        }
        if mask.len() != n {
            return Err(UndistortError::BufferSize { got: mask.len(), expected: n });
        }
        let (mut out, mut m) = (vec![0u8; 3 * n], vec![0u8; n]);
        if !self.remap_blocks::<3, true>(rgb, &mut out, mask, &mut m) {
            self.remap_general(rgb, 3, &mut out);
            self.remap_general(mask, 1, &mut m);
            threshold_mask(&mut m);
        }
        self.zero_outside(&mut out, 3);
        self.zero_outside(&mut m, 1);
        Ok((out, m))
    }

    /// [`UndistortMap::remap_u8`] for any channel count, every tap checked (images narrower
    /// or lower than 2 pixels, other channel counts).
    fn remap_general(&self, src: &[u8], channels: usize, out: &mut [u8]) {
        if channels == 0 {
            return;
        }
        for (px, &b) in out.chunks_exact_mut(channels).zip(&self.bil) {
            let (j, dx, dy, wt) = self.taps(b);
            let taps = [j, j + dx, j + dy, j + dy + dx];
            for (c, o) in px.iter_mut().enumerate() {
                let at = |t: usize| src.get(taps[t] * channels + c).copied().map_or(0, u32::from);
                let v = wt[0] * at(0) + wt[1] * at(1) + wt[2] * at(2) + wt[3] * at(3);
                *o = ((v + HALF_SUM) >> (2 * FRAC_BITS)) as u8;
            }
        }
    }

    /// The block path of [`UndistortMap::remap_u8`] for `C` channels (and, when `M`, of
    /// [`UndistortMap::remap_mask`] of `mask` into `mask_out` in the same pass; outside pixels
    /// are left to the caller):
    /// per [`BLOCK`] output pixels, the four taps of every channel are copied into planes
    /// (scalar: the taps are two pairs of adjacent source pixels, all inside the image), and
    /// the weighted sums run over the planes, a branch-free loop that the compiler vectorises
    /// (eight pixels per AVX2 instruction through [`geloc_core::simd::dispatch`]). `false`
    /// (nothing written) for images narrower or lower than 2 pixels, whose taps are not all
    /// inside.
    fn remap_blocks<const C: usize, const M: bool>(
        &self,
        src: &[u8],
        out: &mut [u8],
        mask: &[u8],
        mask_out: &mut [u8],
    ) -> bool {
        let (w, h) = (self.width, self.height);
        let n = w * h;
        let row = C * w;
        if w < 2 || h < 2 || !(C == 1 || C == 3) || src.len() != C * n || out.len() != C * n {
            return false;
        }
        if M && (mask.len() != n || mask_out.len() != n) {
            return false;
        }
        // With the image at least 2 x 2, every stored tap satisfies `off + w + 1 < n`, so
        // these clamps never change an offset; they only let each copy need no other check.
        let (Some(lim), Some(mlim)) = ((C * n).checked_sub(row + 2 * C), n.checked_sub(w + 2))
        else {
            return false;
        };
        // The sources of the top and the bottom taps, cut so that an offset `<= lim` (`mlim`)
        // has its 2 C (2) bytes in both.
        let (Some(top), Some(bot)) = (src.get(..lim + 2 * C), src.get(row..row + lim + 2 * C))
        else {
            return false;
        };
        let (mtop, mbot) = if M {
            match (mask.get(..mlim + 2), mask.get(w..w + mlim + 2)) {
                (Some(t), Some(b)) => (t, b),
                _ => return false,
            }
        } else {
            (&[][..], &[][..])
        };
        geloc_core::simd::dispatch(
            #[inline(always)]
            || {
                let mut st = Stage::default();
                let out_blocks = out.chunks_mut(BLOCK * C);
                let mut mask_blocks = mask_out.chunks_mut(BLOCK);
                for (bils, o) in self.bil.chunks(BLOCK).zip(out_blocks) {
                    for (k, b) in (0..BLOCK).zip(bils) {
                        st.q[k] = u32::from(b.qx) | (u32::from(b.qy) << 16);
                        let j = (C * b.off as usize).min(lim);
                        let (t, d) = (top.get(j..j + 2 * C), bot.get(j..j + 2 * C));
                        if let (Some(t), Some(d)) = (t, d) {
                            [st.tl[k], st.tr[k]] = tap_words(t);
                            [st.bl[k], st.br[k]] = tap_words(d);
                        }
                        if M {
                            let j = (b.off as usize).min(mlim);
                            let (t, d) = (mtop.get(j..j + 2), mbot.get(j..j + 2));
                            if let (Some(&[t0, t1]), Some(&[d0, d1])) = (t, d) {
                                st.mw[k] = u32::from_le_bytes([t0, t1, d0, d1]);
                            }
                        }
                    }
                    st.blend_block::<C>(M);
                    for (k, px) in (0..BLOCK).zip(o.chunks_exact_mut(C)) {
                        for (c, v) in px.iter_mut().enumerate() {
                            *v = st.res[c][k];
                        }
                    }
                    if let Some(mo) = mask_blocks.next().filter(|_| M) {
                        for (o, &v) in mo.iter_mut().zip(&st.res[3]) {
                            *o = if v < 255 { 0 } else { 255 };
                        }
                    }
                }
            },
        );
        true
    }

    /// Resamples an anonymisation mask: 255 where valid, 0 where any anonymised weight
    /// survives the rounding, and 0 outside the source image.
    pub fn remap_mask(&self, mask: &[u8]) -> Result<Vec<u8>, UndistortError> {
        let mut m = self.remap_u8(mask, 1)?;
        threshold_mask(&mut m);
        Ok(m)
    }

    /// An all-valid mask pushed through the map (0 only outside the source image).
    pub fn coverage_mask(&self) -> Vec<u8> {
        self.near.iter().map(|&j| if j == NO_SOURCE { 0 } else { 255 }).collect()
    }

    /// Resamples per-pixel values by nearest neighbour (`round` of the source position; no
    /// value is ever interpolated, so depth never blends across an edge); `outside` where the
    /// source position is outside the image.
    pub fn remap_nearest<T: Copy>(&self, src: &[T], outside: T) -> Result<Vec<T>, UndistortError> {
        let expected = self.width * self.height;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        // `NO_SOURCE` is never a valid index (the map has fewer than 2^32 - 1 pixels).
        Ok(self.near.iter().map(|&j| src.get(j as usize).copied().unwrap_or(outside)).collect())
    }
}

/// Output pixels per block of [`UndistortMap::remap_u8`]'s block path.
const BLOCK: usize = 64;

/// One block of the block path, planar (index `k` = pixel of the block): the source words
/// of the four taps ([`tap_words`]: `tl, tr` top-left and top-right, `bl, br` bottom), the
/// mask's four taps as the bytes of one word (`mw`), the fractions `q` (x in the low, y in
/// the high 16 bits) and the results per channel
/// (`res[3]`: the mask).
struct Stage {
    tl: [u32; BLOCK],
    tr: [u32; BLOCK],
    bl: [u32; BLOCK],
    br: [u32; BLOCK],
    mw: [u32; BLOCK],
    q: [u32; BLOCK],
    wt: [[u32; BLOCK]; 4],
    res: [[u8; BLOCK]; 4],
}

impl Default for Stage {
    fn default() -> Self {
        let z = [0u32; BLOCK];
        Stage { tl: z, tr: z, bl: z, br: z, mw: z, q: z, wt: [z; 4], res: [[0u8; BLOCK]; 4] }
    }
}

impl Stage {
    /// The weighted sums of the staged block, `C` channels (and the mask): branch-free loops
    /// over the planes, which the compiler vectorises.
    #[inline(always)]
    fn blend_block<const C: usize>(&mut self, mask: bool) {
        let q = &self.q;
        let [w0, w1, w2, w3] = &mut self.wt;
        for k in 0..BLOCK {
            [w0[k], w1[k], w2[k], w3[k]] = weights(q[k] & 0xffff, q[k] >> 16);
        }
        let rb = 8 * right_byte(C);
        for c in 0..C {
            let words = [&self.tl, &self.tr, &self.bl, &self.br];
            let l = 8 * c as u32;
            blend(words, [l, l + rb, l, l + rb], &self.wt, &mut self.res[c]);
        }
        if mask {
            let words = [&self.mw; 4];
            blend(words, [0, 8, 16, 24], &self.wt, &mut self.res[3]);
        }
    }
}

/// The source words of a pair of adjacent taps (`p`: their `2 C` bytes, C = 1 or 3): channel
/// `c` of the left tap is byte `c` of the first word, of the right tap byte
/// [`right_byte`]`(C) + c` of the second (for C = 3 the words are bytes 0..4 and 2..6, two
/// loads).
#[inline(always)]
fn tap_words(p: &[u8]) -> [u32; 2] {
    if p.len() == 6 {
        if let (Some(a), Some(b)) = (p.first_chunk::<4>(), p.last_chunk::<4>()) {
            return [u32::from_le_bytes(*a), u32::from_le_bytes(*b)];
        }
    }
    match *p {
        [a, b] => [u32::from(a), u32::from(b)],
        _ => [0, 0],
    }
}

/// Byte of channel 0 of the right tap in its [`tap_words`] word.
#[inline(always)]
const fn right_byte(channels: usize) -> u32 {
    if channels == 3 {
        1
    } else {
        0
    }
}

/// The weighted sums of one plane of a block: tap `i` (top-left, top-right, bottom-left,
/// bottom-right) of pixel `k` is byte `shifts[i] / 8` of `words[i][k]`, its weight
/// `wt[i][k]`.
#[inline(always)]
fn blend(
    words: [&[u32; BLOCK]; 4],
    shifts: [u32; 4],
    wt: &[[u32; BLOCK]; 4],
    out: &mut [u8; BLOCK],
) {
    let [t0, t1, t2, t3] = words;
    let [s0, s1, s2, s3] = shifts;
    let [w0, w1, w2, w3] = wt;
    for k in 0..BLOCK {
        let v = w0[k] * ((t0[k] >> s0) & 255)
            + w1[k] * ((t1[k] >> s1) & 255)
            + w2[k] * ((t2[k] >> s2) & 255)
            + w3[k] * ((t3[k] >> s3) & 255);
        // At most 255 * ONE^2 + HALF_SUM < 2^31; the result is at most 255.
        out[k] = ((v + HALF_SUM) >> (2 * FRAC_BITS)) as u8;
    }
}

/// A resampled mask to 255 (valid) where it is 255 and 0 elsewhere.
fn threshold_mask(m: &mut [u8]) {
    for v in m {
        *v = if *v < 255 { 0 } else { 255 };
    }
}

/// The integer bilinear weights of fractions `qx, qy` (1/2048 px): top-left, top-right,
/// bottom-left, bottom-right, summing to `ONE^2`.
#[inline(always)]
fn weights(qx: u32, qy: u32) -> [u32; 4] {
    [(ONE - qx) * (ONE - qy), qx * (ONE - qy), (ONE - qx) * qy, qx * qy]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xorshift in [0, 1).
    fn rng(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Source positions of every output pixel: random ones (some outside), and the cases at
    /// the border: exactly on the last column / row, just below them (the fraction rounds to
    /// 1), integers, just outside, NaN.
    fn positions(w: usize, h: usize, seed: u64) -> Vec<(f64, f64)> {
        let mut r = rng(seed);
        let (wm, hm) = (w as f64 - 1.0, h as f64 - 1.0);
        let special = |m: f64, r: &mut dyn FnMut() -> f64| match (r() * 8.0) as u32 {
            0 => m,
            1 => m - 1e-9,
            2 => (r() * (m + 1.0)).floor().min(m),
            3 => m + 1e-9,
            4 => -1e-9,
            5 => 0.0,
            _ => r() * (m + 1.0) - 0.5,
        };
        (0..w * h)
            .map(|_| match (r() * 10.0) as u32 {
                0 => (f64::NAN, 0.0),
                1..=4 => (special(wm, &mut r), special(hm, &mut r)),
                _ => (r() * (wm + 1.0) - 0.5, r() * (hm + 1.0) - 0.5),
            })
            .collect()
    }

    /// The module docs' rule, from the position itself: the bilinear source sample
    /// (top-left tap, 1/2048 fractions) and the nearest pixel, `None` outside.
    fn rule(
        (sx, sy): (f64, f64),
        w: usize,
        h: usize,
        region: SourceRegion,
    ) -> Option<((usize, usize, u32, u32), usize)> {
        let ok = |s: f64, m: f64| match region {
            SourceRegion::Closed => s >= 0.0 && s <= m,
            SourceRegion::HalfOpen => s >= 0.0 && s < m,
        };
        if !(ok(sx, w as f64 - 1.0) && ok(sy, h as f64 - 1.0)) {
            return None;
        }
        let (x0, y0) = (sx.floor(), sy.floor());
        let (fx, fy) = (((sx - x0) * 4096.0).trunc() as u32, ((sy - y0) * 4096.0).trunc() as u32);
        let (x0, y0) = (x0 as usize, y0 as usize);
        let nx = (x0 + usize::from(fx >= 2048)).min(w - 1);
        let ny = (y0 + usize::from(fy >= 2048)).min(h - 1);
        Some(((x0, y0, fx.div_ceil(2), fy.div_ceil(2)), ny * w + nx))
    }

    /// Bilinear value of channel `c` by the rule (taps of weight 0 past the image not read).
    fn bilinear_ref(src: &[u8], w: usize, ch: usize, c: usize, t: (usize, usize, u32, u32)) -> u8 {
        let (x0, y0, qx, qy) = t;
        let taps = [
            (x0, y0, (2048 - qx) * (2048 - qy)),
            (x0 + 1, y0, qx * (2048 - qy)),
            (x0, y0 + 1, (2048 - qx) * qy),
            (x0 + 1, y0 + 1, qx * qy),
        ];
        let mut v = 0u64;
        for (x, y, wt) in taps {
            if wt > 0 {
                v += u64::from(wt) * u64::from(src[(y * w + x) * ch + c]);
            }
        }
        ((v + (1 << 21)) >> 22) as u8
    }

    #[test]
    fn remaps_equal_the_rule_on_random_maps_and_borders() {
        let k = Intrinsics { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0 };
        let sizes = [(37, 23), (7, 5), (2, 2), (1, 4), (4, 1), (1, 1), (64, 3)];
        let mut checked = [0usize; 3];
        for (si, &(w, h)) in sizes.iter().enumerate() {
            for region in [SourceRegion::Closed, SourceRegion::HalfOpen] {
                let pos = positions(w, h, 0x51_7cc1_b727_220a ^ si as u64);
                let mut it = pos.iter();
                let map =
                    UndistortMap::from_normalized(&k, w, h, region, |_, _| *it.next().unwrap());
                let mut r = rng(99 + si as u64);
                for ch in [1usize, 3, 4] {
                    // Values near 255 too, so that the mask threshold is exercised.
                    let src: Vec<u8> = (0..w * h * ch)
                        .map(|_| if r() < 0.7 { 255 } else { (r() * 256.0) as u8 })
                        .collect();
                    let out = map.remap_u8(&src, ch).unwrap();
                    for (i, p) in pos.iter().enumerate() {
                        for c in 0..ch {
                            let want = rule(*p, w, h, region)
                                .map_or(0, |(t, _)| bilinear_ref(&src, w, ch, c, t));
                            assert_eq!(out[i * ch + c], want, "{w}x{h} ch {ch} px {i} at {p:?}");
                        }
                    }
                    if ch == 3 {
                        // The fused pass equals the two calls.
                        let mask: Vec<u8> = src.iter().step_by(3).copied().collect();
                        let (rgb, m) = map.remap_rgb_and_mask(&src, &mask).unwrap();
                        assert_eq!(rgb, out);
                        assert_eq!(m, map.remap_mask(&mask).unwrap());
                        assert!(map.remap_rgb_and_mask(&src, &mask[1..]).is_err());
                    }
                    if ch == 1 {
                        let m = map.remap_mask(&src).unwrap();
                        let want: Vec<u8> =
                            out.iter().map(|&v| if v == 255 { 255 } else { 0 }).collect();
                        assert_eq!(m, want);
                        let near = map.remap_nearest(&src, 7).unwrap();
                        let cover = map.coverage_mask();
                        for (i, p) in pos.iter().enumerate() {
                            let rl = rule(*p, w, h, region);
                            assert_eq!(near[i], rl.map_or(7, |(_, j)| src[j]), "nearest {i}");
                            assert_eq!(cover[i], if rl.is_some() { 255 } else { 0 });
                            checked[usize::from(rl.is_some())] += 1;
                            if rl.is_some_and(|((x, y, _, _), _)| x + 1 == w || y + 1 == h) {
                                checked[2] += 1;
                            }
                        }
                    }
                }
                assert!(map.remap_u8(&[0u8; 3], 2).is_err() || w * h * 2 == 3);
            }
        }
        // Outside pixels, inside ones and ones on the last column / row were all exercised.
        assert!(checked.iter().all(|&n| n > 50), "{checked:?}");
    }
}
