//! The undistortion map ([`UndistortMap`]): per output pixel, the bilinear sample and the
//! nearest source pixel of its position in the distorted image, and the runs of output pixels
//! outside the source (see [`super`] for the rules); nearest-neighbour resampling.

use geloc_core::Intrinsics;

use super::{Fisheye, Lens, SourceRegion, UndistortError, BLOCK, FRAC_BITS, ONE, STORE_SCALE};

/// One output pixel's bilinear sample: the top-left tap `off` (a source pixel index) and the
/// fractions `qx, qy` in 1/2048 px (`0..=ONE`). A tap on the last column (row), whose
/// fraction is 0, is stored one column (row) to the left (up) with fraction `ONE`: the same
/// four integer weights on the same pixels, and all four taps are inside the image (when it
/// is at least 2 x 2), so sampling needs no per-pixel branch. Outside pixels hold tap 0 and
/// are zeroed afterwards from [`UndistortMap::outside`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Bilinear {
    pub(super) off: u32,
    pub(super) qx: u16,
    pub(super) qy: u16,
}

/// `near` of a pixel outside the source image.
pub(super) const NO_SOURCE: u32 = u32::MAX;

/// Per output pixel, where it samples the distorted image (see the module docs).
#[derive(Debug, Clone)]
pub struct UndistortMap {
    /// Output (and source) width.
    pub width: usize,
    /// Output (and source) height.
    pub height: usize,
    /// Bilinear sample per output pixel.
    pub(super) bil: Vec<Bilinear>,
    /// Nearest source pixel per output pixel ([`NO_SOURCE`]: outside).
    pub(super) near: Vec<u32>,
    /// Runs `start..end` of output pixels outside the source image, in order.
    pub(super) outside: Vec<(u32, u32)>,
    /// Per [`BLOCK`] output pixels (the block path of the remap): the first and the last
    /// source row any bilinear tap of the block reads.
    pub(super) block_rows: Vec<(u32, u32)>,
}

impl UndistortMap {
    /// The map from pinhole `k` (output) pixels to `lens` (source) pixels, both
    /// `width x height` ([`SourceRegion::Closed`]).
    pub fn new<'a>(lens: impl Into<Lens<'a>>, k: &Intrinsics, width: usize, height: usize) -> Self {
        let lens = lens.into();
        if let Lens::Fisheye(f) = lens {
            if let Some(map) = Self::fisheye_mirrored(f, k, width, height) {
                return map;
            }
        }
        Self::from_normalized(k, width, height, SourceRegion::Closed, |a, b| {
            lens.project_normalized(a, b)
        })
    }

    /// [`UndistortMap::new`] of a fisheye lens whose pinhole `k` is centred, so that the
    /// normalised coordinates of column `W - 1 - u` (row `H - 1 - v`) are exactly those of
    /// column `u` (row `v`) negated (checked; `None` otherwise): the radial scale
    /// ([`Fisheye::radial_scale`], the costly part: `hypot`, `atan`) is the same at the four
    /// mirrored pixels, so it is computed for one quadrant and reused; every position is then
    /// the same as [`Fisheye::project_normalized`]'s, bit for bit.
    pub(super) fn fisheye_mirrored(
        f: &Fisheye,
        k: &Intrinsics,
        width: usize,
        height: usize,
    ) -> Option<Self> {
        let mirrored = |n: usize, c: f64, fl: f64| {
            let x = |i: usize| (i as f64 - c) / fl;
            // (As values: the middle column of an odd width is 0 = -0, its own mirror.)
            (0..n).all(|i| x(i) == -x(n - 1 - i))
        };
        if width == 0 || !(mirrored(width, k.cx, k.fx) && mirrored(height, k.cy, k.fy)) {
            return None;
        }
        let half = width.div_ceil(2);
        // Scales of the pixels `u <= W - 1 - u`, `v <= H - 1 - v`, row-major: each is pushed
        // when that pixel is reached, before any of its mirror images.
        let mut scales: Vec<f64> = Vec::with_capacity(half * height.div_ceil(2));
        let (mut u, mut v) = (0usize, 0usize);
        Some(Self::from_normalized(k, width, height, SourceRegion::Closed, |a, b| {
            let i = v.min(height - 1 - v) * half + u.min(width - 1 - u);
            let s = match scales.get(i) {
                Some(&s) => s,
                None => {
                    let s = f.radial_scale(a, b);
                    if i == scales.len() {
                        scales.push(s);
                    }
                    s
                }
            };
            u += 1;
            if u == width {
                (u, v) = (0, v + 1);
            }
            f.project_scaled(a, b, s)
        }))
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
        Self::from_normalized_rows(k, width, height, region, |b, cols, out| {
            for (o, &a) in out.iter_mut().zip(cols) {
                *o = source(a, b);
            }
        })
    }

    /// [`UndistortMap::from_normalized`] with the source positions given a row at a time:
    /// `source_row(b, cols, out)` writes the position of every normalised column `cols[u]`
    /// at normalised row `b` into `out[u]` (rows in order; `out` holds the previous row on
    /// entry), so that a lens model can compute a row in one loop the compiler vectorises.
    pub fn from_normalized_rows(
        k: &Intrinsics,
        width: usize,
        height: usize,
        region: SourceRegion,
        mut source_row: impl FnMut(f64, &[f64], &mut [(f64, f64)]),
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
        let half = 1u32 << FRAC_BITS;
        // (Pixel indices are u32 and coordinates i32: a larger map samples nothing; the
        // callers' allocation limits are far below that.)
        let addressable = n < NO_SOURCE as usize && width.max(height) <= i32::MAX as usize;
        let rows = bil.chunks_exact_mut(width.max(1)).zip(near.chunks_exact_mut(width.max(1)));
        // The source positions of one row: computed first, then converted (two simple loops).
        // (Every row's positions overwrite the previous row's: one buffer, zeroed once.)
        let mut pos: Vec<(f64, f64)> = vec![(0.0, 0.0); width];
        let last = (width.saturating_sub(1), height.saturating_sub(1));
        for (v, (brow, nrow)) in rows.enumerate() {
            let b = (v as f64 - k.cy) / k.fy;
            source_row(b, &cols, &mut pos);
            for (u, ((bo, no), &(sx, sy))) in
                brow.iter_mut().zip(nrow.iter_mut()).zip(&pos).enumerate()
            {
                if !(inside(sx, wm) && inside(sy, hm) && addressable) {
                    let i = (v * width + u) as u32;
                    match outside.last_mut() {
                        Some(run) if run.1 == i => run.1 = i + 1,
                        _ => outside.push((i, i + 1)),
                    }
                    continue;
                }
                // 0 <= s <= size - 1 here: `s * 4096` is exact (a power of two) and its
                // truncation is `4096 floor(s) + trunc(4096 (s - floor(s)))` (the integer part
                // times 4096 is an integer; `s - floor(s)` is exact), i.e. the pixel and the
                // fraction in 1/4096 px, from one conversion.
                let (tx, ty) = ((sx * STORE_SCALE) as i64, (sy * STORE_SCALE) as i64);
                let (x0, y0) = ((tx >> (FRAC_BITS + 1)) as usize, (ty >> (FRAC_BITS + 1)) as usize);
                let mask = (1i64 << (FRAC_BITS + 1)) - 1;
                let (fx, fy) = ((tx & mask) as u32, (ty & mask) as u32);
                // Nearest: `frac >= 1/2` is exact at 1/4096 px.
                let nx = (x0 + usize::from(fx >= half)).min(last.0);
                let ny = (y0 + usize::from(fy >= half)).min(last.1);
                *no = (ny * width + nx) as u32;
                // Half-up round of the 1/4096 fraction to 1/2048: 0..=ONE; ONE only for a
                // fraction above 1 - 1/4096, whose position is not on the last column / row.
                let (mut qx, mut qy) = ((fx + 1) >> 1, (fy + 1) >> 1);
                let (mut tx, mut ty) = (x0, y0);
                if tx == last.0 && tx > 0 {
                    (tx, qx) = (tx - 1, ONE);
                }
                if ty == last.1 && ty > 0 {
                    (ty, qy) = (ty - 1, ONE);
                }
                *bo = Bilinear { off: (ty * width + tx) as u32, qx: qx as u16, qy: qy as u16 };
            }
        }
        let block_rows = block_rows(&bil, width, height);
        Self { width, height, bil, near, outside, block_rows }
    }

    /// Sets the outside pixels of an output of `channels` values per pixel to 0.
    pub(super) fn zero_outside<T: Copy + Default>(&self, out: &mut [T], channels: usize) {
        for &(s, e) in &self.outside {
            if let Some(run) = out.get_mut(s as usize * channels..e as usize * channels) {
                run.fill(T::default());
            }
        }
    }

    /// An all-valid mask pushed through the map (0 only outside the source image).
    pub fn coverage_mask(&self) -> Vec<u8> {
        self.near.iter().map(|&j| if j == NO_SOURCE { 0 } else { 255 }).collect()
    }

    /// [`UndistortMap::remap_nearest`] of `src` with `outside = 0`, zeroed where the same
    /// resampling of `mask` is below 255 (one pass instead of two remaps and a select).
    pub fn remap_nearest_masked(
        &self,
        src: &[f32],
        mask: &[u8],
    ) -> Result<Vec<f32>, UndistortError> {
        let expected = self.width * self.height;
        for got in [src.len(), mask.len()] {
            if got != expected {
                return Err(UndistortError::BufferSize { got, expected });
            }
        }
        Ok(self
            .near
            .iter()
            .map(|&j| match (src.get(j as usize), mask.get(j as usize)) {
                (Some(&v), Some(&255)) => v,
                _ => 0.0,
            })
            .collect())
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

/// [`UndistortMap::block_rows`] of the samples `bil` of a `width x height` map: per block of
/// [`BLOCK`] samples, the smallest top-tap row and the largest bottom-tap row (the row below
/// the top tap, at most the last row).
fn block_rows(bil: &[Bilinear], width: usize, height: usize) -> Vec<(u32, u32)> {
    let last = height.saturating_sub(1) as u32;
    let w = width.max(1) as u32;
    bil.chunks(BLOCK)
        .map(|b| {
            let rows = b.iter().map(|t| t.off / w);
            let lo = rows.clone().min().unwrap_or(0);
            let hi = rows.max().unwrap_or(0);
            (lo, (hi + 1).min(last))
        })
        .collect()
}
