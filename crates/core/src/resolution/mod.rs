//! The resolution pipeline: DUSt3R's `_crop_resize_if_necessary` (datasets.md §1.6) as pure
//! functions that return the crop boxes, the scale and the new K, plus grid-aligned crops
//! between buckets. [`apply`] carries a plan out on depth (nearest) and RGB.
//!
//! Steps of [`plan_crop_resize`], all in the OpenCV pixel-centre convention:
//! 1. principal-point-centred crop: `(cx, cy) = round_half_even(K[:2, 2])`,
//!    `mx = min(cx, W - cx)`, `my = min(cy, H - cy)`, box `(cx - mx, cy - my, cx + mx, cy + my)`;
//! 2. orientation: if `H > 1.1 W` the resolution is transposed (portrait); if
//!    `0.9 < H / W < 1.1` and the resolution is not square it is transposed when the caller's
//!    coin (`flip_near_square`, DUSt3R's `rng.integers(2)`) says so;
//! 3. target = resolution + `jitter` on both axes (DUSt3R's `aug_crop` draw; 0 for none);
//! 4. rescale to cover the target: `s = max(tw / W, th / H) + 1e-8`, new size
//!    `floor(W s) x floor(H s)`; `fx' = s fx`, `cx' = s (cx + 0.5) - 0.5 - off_x` with
//!    `off_x = (W s - floor(W s)) / 2` (the sub-pixel floor loss is cropped symmetrically);
//! 5. centre crop to the resolution: `(l, t) = round_half_even((size - resolution) / 2)`,
//!    `cx -= l`, `cy -= t` (integer, exact).
//!
//! Integer roundings follow numpy (`round` = half to even). Depth and RGB are resampled with
//! exactly the pixel mapping that K encodes (see [`apply`]), so K stays exact for them.
//!
//! Differences from DUSt3R, all deliberate: geometry is f64 (DUSt3R's K is float32, so its K
//! differs from ours by float32 rounding, ~1e-5 relative); the step-5 offset is the exact
//! `margin / 2` rounded half to even, where DUSt3R rounds the float32 difference
//! `K - K2`, whose value for odd margins (x.5) is decided by float32 noise; depth and RGB
//! sampling follow K exactly (see [`apply`] and [`filter`]).

pub mod apply;
pub mod bucket;
pub mod filter;

pub use bucket::Bucket;
pub use filter::Filter;

use crate::grid::STRIDE;
use crate::{CoreError, Intrinsics};

/// A crop window: `width x height` pixels whose top-left pixel is (left, top) in the source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CropBox {
    /// First column kept.
    pub left: usize,
    /// First row kept.
    pub top: usize,
    /// Number of columns kept.
    pub width: usize,
    /// Number of rows kept.
    pub height: usize,
}

impl CropBox {
    /// The whole `width x height` image.
    pub fn full(width: usize, height: usize) -> Self {
        Self { left: 0, top: 0, width, height }
    }

    /// One past the last column kept (PIL's `r`).
    pub fn right(&self) -> usize {
        self.left + self.width
    }

    /// One past the last row kept (PIL's `b`).
    pub fn bottom(&self) -> usize {
        self.top + self.height
    }

    /// Error unless the window lies inside a `width x height` image and is not empty.
    pub fn check_inside(&self, width: usize, height: usize) -> Result<(), CoreError> {
        let ok = self.width > 0
            && self.height > 0
            && self.left.checked_add(self.width).is_some_and(|r| r <= width)
            && self.top.checked_add(self.height).is_some_and(|b| b <= height);
        if ok {
            Ok(())
        } else {
            Err(CoreError::InvalidGeometry(format!(
                "crop {self:?} outside a {width}x{height} image"
            )))
        }
    }

    /// K of the cropped image (principal point minus the integer offset; exact).
    pub fn intrinsics(&self, k: &Intrinsics) -> Intrinsics {
        k.cropped(self.left as f64, self.top as f64)
    }
}

/// numpy's `round`: nearest integer, ties to even.
pub fn round_half_even(x: f64) -> f64 {
    x.round_ties_even()
}

/// Step 1: the largest window symmetric about the rounded principal point.
pub fn principal_point_crop(
    width: usize,
    height: usize,
    k: &Intrinsics,
) -> Result<CropBox, CoreError> {
    let (cx, cy) = (round_half_even(k.cx), round_half_even(k.cy));
    let (w, h) = (width as f64, height as f64);
    if !(cx > 0.0 && cx < w && cy > 0.0 && cy < h) {
        return Err(CoreError::InvalidGeometry(format!(
            "principal point ({}, {}) rounds outside the {width}x{height} image",
            k.cx, k.cy
        )));
    }
    let (mx, my) = (cx.min(w - cx), cy.min(h - cy));
    // All values are integers in (0, size), so the casts are exact.
    Ok(CropBox {
        left: (cx - mx) as usize,
        top: (cy - my) as usize,
        width: (2.0 * mx) as usize,
        height: (2.0 * my) as usize,
    })
}

/// Step 2: the (width, height) of the output for an image of `width x height`, given the
/// landscape `resolution` (w >= h) and the coin for near-square images.
pub fn oriented_resolution(
    width: usize,
    height: usize,
    resolution: (usize, usize),
    flip_near_square: bool,
) -> (usize, usize) {
    let (w, h) = (width as f64, height as f64);
    let flipped = (resolution.1, resolution.0);
    let portrait = h > 1.1 * w;
    let near_square = 0.9 < h / w && h / w < 1.1 && resolution.0 != resolution.1;
    if portrait || (near_square && flip_near_square) {
        flipped
    } else {
        resolution
    }
}

/// Step 4: an exact rescale by `scale` of a `in_w x in_h` image to `out_w x out_h` pixels,
/// the sub-pixel remainder `(in * scale - out)` split evenly on both sides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rescale {
    /// Input width.
    pub in_w: usize,
    /// Input height.
    pub in_h: usize,
    /// Output width `floor(in_w * scale)`.
    pub out_w: usize,
    /// Output height `floor(in_h * scale)`.
    pub out_h: usize,
    /// The factor (DUSt3R's `scale_final`, including its `+ 1e-8`).
    pub scale: f64,
}

impl Rescale {
    /// DUSt3R's `rescale_image_depthmap` to cover `target`: `s = max(tw / W, th / H) + 1e-8`.
    pub fn to_cover(
        in_w: usize,
        in_h: usize,
        target_w: usize,
        target_h: usize,
    ) -> Result<Self, CoreError> {
        if in_w == 0 || in_h == 0 || target_w == 0 || target_h == 0 {
            return Err(CoreError::InvalidGeometry(format!(
                "rescale {in_w}x{in_h} to cover {target_w}x{target_h}"
            )));
        }
        let s = (target_w as f64 / in_w as f64).max(target_h as f64 / in_h as f64) + 1e-8;
        Self::with_scale(in_w, in_h, s)
    }

    /// Rescale by an explicit factor; the output size is `floor(in * scale)`.
    pub fn with_scale(in_w: usize, in_h: usize, scale: f64) -> Result<Self, CoreError> {
        let (ow, oh) = ((in_w as f64 * scale).floor(), (in_h as f64 * scale).floor());
        // Bound the output (and so every later allocation) to 2^15 pixels a side.
        if !(scale > 0.0 && ow >= 1.0 && oh >= 1.0 && ow <= 32768.0 && oh <= 32768.0) {
            return Err(CoreError::InvalidGeometry(format!(
                "rescale of {in_w}x{in_h} by {scale} gives {ow}x{oh}"
            )));
        }
        Ok(Self { in_w, in_h, out_w: ow as usize, out_h: oh as usize, scale })
    }

    /// Offsets (x, y) of the output window inside the exactly scaled image.
    pub fn offset(&self) -> (f64, f64) {
        (
            0.5 * (self.in_w as f64 * self.scale - self.out_w as f64),
            0.5 * (self.in_h as f64 * self.scale - self.out_h as f64),
        )
    }

    /// K of the rescaled image (DUSt3R's `camera_matrix_of_crop` with `scaling = s`).
    pub fn intrinsics(&self, k: &Intrinsics) -> Intrinsics {
        let (ox, oy) = self.offset();
        k.scaled(self.scale, self.scale).cropped(ox, oy)
    }

    /// The input pixel-centre coordinate of output pixel-centre coordinate (u, v).
    pub fn to_input(&self, u: f64, v: f64) -> (f64, f64) {
        let (ox, oy) = self.offset();
        ((u + 0.5 + ox) / self.scale - 0.5, (v + 0.5 + oy) / self.scale - 0.5)
    }
}

/// Step 5: the centred `out_w x out_h` window of a `width x height` image, offsets rounded
/// half to even (DUSt3R `bbox_from_intrinsics_in_out` with `offset_factor = 0.5`).
pub fn centre_crop(
    width: usize,
    height: usize,
    out_w: usize,
    out_h: usize,
) -> Result<CropBox, CoreError> {
    if out_w > width || out_h > height {
        return Err(CoreError::InvalidGeometry(format!(
            "centre crop {out_w}x{out_h} larger than the {width}x{height} image"
        )));
    }
    let half = |m: usize| round_half_even(m as f64 / 2.0) as usize;
    let b = CropBox {
        left: half(width - out_w),
        top: half(height - out_h),
        width: out_w,
        height: out_h,
    };
    b.check_inside(width, height)?;
    Ok(b)
}

/// The full plan of `_crop_resize_if_necessary` for one view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropResizePlan {
    /// Input width.
    pub input_width: usize,
    /// Input height.
    pub input_height: usize,
    /// Step 1 window, in input pixels.
    pub pp_crop: CropBox,
    /// Step 4 rescale of the step-1 window.
    pub rescale: Rescale,
    /// Step 5 window, in rescaled pixels; its size is the output size.
    pub final_crop: CropBox,
    /// K of the output image.
    pub intrinsics: Intrinsics,
}

impl CropResizePlan {
    /// Output (width, height).
    pub fn output_size(&self) -> (usize, usize) {
        (self.final_crop.width, self.final_crop.height)
    }

    /// The input pixel-centre coordinate of output pixel-centre coordinate (u, v).
    pub fn to_input(&self, u: f64, v: f64) -> (f64, f64) {
        let (x, y) =
            self.rescale.to_input(u + self.final_crop.left as f64, v + self.final_crop.top as f64);
        (x + self.pp_crop.left as f64, y + self.pp_crop.top as f64)
    }
}

/// Plan DUSt3R's crop / rescale / crop for a `width x height` view with intrinsics `k`,
/// landscape `resolution` (w >= h), the near-square orientation coin and the scale jitter.
pub fn plan_crop_resize(
    width: usize,
    height: usize,
    k: &Intrinsics,
    resolution: (usize, usize),
    flip_near_square: bool,
    jitter: usize,
) -> Result<CropResizePlan, CoreError> {
    k.validate()?;
    if resolution.0 < resolution.1 || resolution.1 == 0 {
        return Err(CoreError::InvalidGeometry(format!(
            "resolution {resolution:?} must be landscape (w >= h > 0)"
        )));
    }
    let pp_crop = principal_point_crop(width, height, k)?;
    let k1 = pp_crop.intrinsics(k);
    let (rw, rh) = oriented_resolution(pp_crop.width, pp_crop.height, resolution, flip_near_square);
    let rescale = Rescale::to_cover(pp_crop.width, pp_crop.height, rw + jitter, rh + jitter)?;
    let k2 = rescale.intrinsics(&k1);
    let final_crop = centre_crop(rescale.out_w, rescale.out_h, rw, rh)?;
    Ok(CropResizePlan {
        input_width: width,
        input_height: height,
        pp_crop,
        rescale,
        final_crop,
        intrinsics: final_crop.intrinsics(&k2),
    })
}

/// A centred crop of a `width x height` image to `bucket` whose offsets are multiples of the
/// grid stride (the centred offset rounded down to a multiple of 8), so grid point (r, c) of
/// the crop is grid point (r + top/8, c + left/8) of the source. Between buckets (all sides
/// multiples of 16) the crop is exactly centred.
pub fn grid_aligned_crop(
    width: usize,
    height: usize,
    bucket: Bucket,
) -> Result<CropBox, CoreError> {
    if !bucket.fits_in(width, height) {
        return Err(CoreError::InvalidGeometry(format!(
            "bucket {bucket} does not fit in a {width}x{height} image"
        )));
    }
    let off = |m: usize| (m / 2) / STRIDE * STRIDE;
    Ok(CropBox {
        left: off(width - bucket.width()),
        top: off(height - bucket.height()),
        width: bucket.width(),
        height: bucket.height(),
    })
}

#[cfg(test)]
mod tests;
