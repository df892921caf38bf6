//! Pass 2 of [`super::remove_hidden_points`]: the pixels whose exact surface is read (around
//! the depths the tile bounds leave undecided), the surface drawn at those pixels only, and
//! the reference's test of each undecided depth.

use geloc_core::DepthMap;

use super::{HiddenScratch, TILE};
use crate::formats::waymo_camera::{CameraProjection, VISIBILITY_SLACK, VISIBILITY_SLACK_M};

/// Draws every kept triangle with a needed pixel into `scratch.inv`, at the needed pixels
/// only (which are reset first).
pub(super) fn surface_at_needed(
    proj: &CameraProjection,
    w: usize,
    h: usize,
    scratch: &mut HiddenScratch,
) {
    let words = w.div_ceil(64);
    let HiddenScratch { inv, need, tris, quads, .. } = &mut *scratch;
    if inv.len() < w * h {
        inv.resize(w * h, 0.0);
    }
    for_each_bit(need, words, w, |i| {
        if let Some(q) = inv.get_mut(i) {
            *q = 0.0;
        }
    });
    let mask = Mask { bits: need, words, w };
    for q in quads.iter() {
        if !any_masked(&mask, q.bbox.map(|v| v as usize)) {
            continue;
        }
        let Some(quad_tris) = tris.get(q.first..q.first + usize::from(q.n)) else { continue };
        for tri in quad_tris {
            let bbox = tri.bbox.map(|v| v as usize);
            // A lone triangle's box is the quad's, already checked.
            if q.n > 1 && !any_masked(&mask, bbox) {
                continue;
            }
            let corner = |i: u32| proj.uvi.get(i as usize).copied();
            if let (Some(a), Some(b), Some(c)) =
                (corner(tri.idx[0]), corner(tri.idx[1]), corner(tri.idx[2]))
            {
                draw(inv, &mask, bbox, [a, b, c]);
            }
        }
    }
}

/// Zeroes the undecided depths that the reference's 3x3 test finds hidden; returns how many.
pub(super) fn remove_behind(depth: &mut DepthMap, scratch: &HiddenScratch) -> usize {
    let (w, h) = (depth.width(), depth.height());
    let words = w.div_ceil(64);
    let HiddenScratch { inv, depth_bits, .. } = scratch;
    let data = depth.data_mut();
    let mut removed = 0;
    for_each_bit(depth_bits, words, w, |i| {
        let (x, y) = (i % w, i / w);
        let mut low = f64::INFINITY;
        for yy in y.saturating_sub(1)..(y + 2).min(h) {
            let row = yy * w;
            for xx in x.saturating_sub(1)..(x + 2).min(w) {
                low = low.min(inv.get(row + xx).copied().unwrap_or(0.0));
            }
        }
        // Every neighbour covered (`q > 0`): the farthest surface is `1 / min q`.
        if low > 0.0 {
            let far = (1.0 / low) as f32;
            let Some(cell) = data.get_mut(i) else { return };
            let d = f64::from(*cell);
            if far.is_finite() && d > f64::from(far) * (1.0 + VISIBILITY_SLACK) + VISIBILITY_SLACK_M
            {
                *cell = 0.0;
                removed += 1;
            }
        }
    });
    removed
}

/// Fills `depth_bits` (pixels with a depth `> 0` that the tile bounds do not show visible,
/// [`visible_by_bound`]) and `need` (those dilated by one pixel in x and y, clipped to the
/// image).
pub(super) fn mark_needed(data: &[f32], w: usize, h: usize, s: &mut HiddenScratch) {
    let words = w.div_ceil(64);
    let tw = w.div_ceil(TILE);
    for v in [&mut s.depth_bits, &mut s.wide, &mut s.need] {
        v.clear();
        v.resize(words * h, 0);
    }
    // Valid bits of the last word of a row.
    let last = match w % 64 {
        0 => u64::MAX,
        r => (1u64 << r) - 1,
    };
    for (y, row) in data.chunks_exact(w).take(h).enumerate() {
        let bits = &mut s.depth_bits[y * words..(y + 1) * words];
        let bounds = s.tile_bound.get((y / TILE) * tw..).unwrap_or(&[]);
        for (n, (b, chunk)) in bits.iter_mut().zip(row.chunks(64)).enumerate() {
            // Depths are sparse: skip runs of zeros (bit patterns ORed, which vectorises).
            if chunk.iter().fold(0u32, |a, d| a | d.to_bits()) == 0 {
                *b = 0;
                continue;
            }
            let mut m = 0u64;
            for (k, &d) in chunk.iter().enumerate() {
                m |= u64::from(d > 0.0) << k;
            }
            let mut todo = 0u64;
            while m != 0 {
                let k = m.trailing_zeros() as usize;
                m &= m - 1;
                let x = n * 64 + k;
                let bound = bounds.get(x / TILE).copied().unwrap_or(f64::INFINITY);
                if !visible_by_bound(f64::from(chunk[k]), bound) {
                    todo |= 1 << k;
                }
            }
            *b = todo;
        }
        let wide = &mut s.wide[y * words..(y + 1) * words];
        for k in 0..words {
            let b = bits[k];
            let prev = if k > 0 { bits[k - 1] >> 63 } else { 0 };
            let next = bits.get(k + 1).map_or(0, |n| n << 63);
            wide[k] = b | (b << 1) | (b >> 1) | prev | next;
        }
        if let Some(l) = wide.last_mut() {
            *l &= last;
        }
    }
    for y in 0..h {
        for k in 0..words {
            let up = if y > 0 { s.wide[(y - 1) * words + k] } else { 0 };
            let down = s.wide.get((y + 1) * words + k).copied().unwrap_or(0);
            s.need[y * words + k] = up | s.wide[y * words + k] | down;
        }
    }
}

/// Calls `f` with the row-major pixel index of every set bit, in order.
fn for_each_bit(bits: &[u64], words: usize, w: usize, mut f: impl FnMut(usize)) {
    for (n, &word) in bits.iter().enumerate() {
        let mut m = word;
        let base = (n / words) * w + (n % words) * 64;
        while m != 0 {
            f(base + m.trailing_zeros() as usize);
            m &= m - 1;
        }
    }
}

/// The pixels to rasterise: one bit per pixel, rows of `words` words.
pub(super) struct Mask<'a> {
    pub(super) bits: &'a [u64],
    pub(super) words: usize,
    pub(super) w: usize,
}

/// Whether a depth `d` at a pixel whose surface `1/z` is at most `bound` is certainly not
/// hidden: the reference's test with the smallest `1/z` of the neighbourhood, `q <= bound`,
/// compares `d` with `g(q) = f64((1 / q) as f32) (1 + slack) + slack_m`, which is
/// non-increasing in `q` (every step is a monotone rounding), so `d <= g(bound) <= g(q)`
/// keeps the depth (and `bound <= 0` means no surface at all).
fn visible_by_bound(d: f64, bound: f64) -> bool {
    if bound > 0.0 {
        let far = (1.0 / bound) as f32;
        // The negation of the reference's `d > ...` (no NaN: `d > 0` and `far` is >= 0).
        d <= f64::from(far) * (1.0 + VISIBILITY_SLACK) + VISIBILITY_SLACK_M
    } else {
        true
    }
}

/// `lanes::setup` then [`draw`].
#[cfg(test)]
pub(super) fn raster_masked(
    inv_buf: &mut [f64],
    mask: &Mask<'_>,
    h: usize,
    t: [[f64; 3]; 3],
    ext: f64,
) {
    if let Some(s) = super::lanes::setup(t, mask.w, h, ext) {
        if any_masked(mask, s.bbox) {
            draw(inv_buf, mask, s.bbox, t);
        }
    }
}

/// Whether the bounding box `[x0, x1, y0, y1]` of a `lanes::setup` triangle holds a masked pixel
/// (most triangles have none: found out before any set-up of [`draw`]).
fn any_masked(mask: &Mask<'_>, bbox: [usize; 4]) -> bool {
    let [xa, xb, y0, y1] = bbox;
    let (wa, wb) = (xa / 64, xb / 64);
    let first = u64::MAX << (xa % 64);
    let last = u64::MAX >> (63 - xb % 64);
    let words = |y: usize| mask.bits.get(y * mask.words + wa..=y * mask.words + wb);
    let masked = |y: usize| match words(y) {
        Some([one]) => one & first & last != 0,
        Some([lo, mid @ .., hi]) => {
            lo & first != 0 || hi & last != 0 || mid.iter().any(|&m| m != 0)
        }
        _ => false,
    };
    (y0..=y1).any(masked)
}

/// Draws a `lanes::setup` triangle `t` with bounding box `bbox`: `waymo_camera::raster` at the masked pixels of the box only, with the same
/// values per pixel. Exactly the same, not just close: the row-constant products of the edge
/// functions are hoisted (the same operations on the same operands), and the edge functions
/// and `1/area` are multiplied by the area's sign `±1` up front. Negation is exact and
/// commutes with rounding, so the signed edge functions are `sign · e` bit for bit (up to the
/// sign of a zero, which the `>= 0` coverage test does not see), and `(Σ sign·e_i · iz_i) ·
/// (sign / area)` is `(Σ e_i · iz_i) / area`'s value; where covered, `1/z` is finite and
/// `>= 0`, so `max` is a plain compare (a zero stays "no surface").
fn draw(inv_buf: &mut [f64], mask: &Mask<'_>, bbox: [usize; 4], t: [[f64; 3]; 3]) {
    let w = mask.w;
    let [xa, xb, y0, y1] = bbox;
    let (wa, wb) = (xa / 64, xb / 64);
    // The bits of `xa..=xb` in the words `wa` and `wb` (the same word when `wa == wb`).
    let first = u64::MAX << (xa % 64);
    let last = u64::MAX >> (63 - xb % 64);
    let area =
        (t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]);
    let sign = if area > 0.0 { 1.0 } else { -1.0 };
    let inv_area = (1.0 / area) * sign;
    let iz = [t[0][2], t[1][2], t[2][2]];
    // Edge k runs from `a[k]` to `b[k]`: `(b - a).u * (py - a.v) - (px - a.u) * (b - a).v`,
    // times `sign`.
    let a = [t[1], t[2], t[0]];
    let b = [t[2], t[0], t[1]];
    let du = [b[0][0] - a[0][0], b[1][0] - a[1][0], b[2][0] - a[2][0]].map(|d| d * sign);
    let dv = [b[0][1] - a[0][1], b[1][1] - a[1][1], b[2][1] - a[2][1]].map(|d| d * sign);
    // Integer-to-float conversions go through `i64` (one instruction; exact below 2^53).
    let mut row_pixels = |y: usize, mut m: u64, k: usize| {
        let py = y as i64 as f64;
        let row = [du[0] * (py - a[0][1]), du[1] * (py - a[1][1]), du[2] * (py - a[2][1])];
        let Some(out) = inv_buf.get_mut(y * w..(y + 1) * w) else { return };
        while m != 0 {
            let x = k * 64 + m.trailing_zeros() as usize;
            m &= m - 1;
            let px = x as i64 as f64;
            let e = [
                row[0] - (px - a[0][0]) * dv[0],
                row[1] - (px - a[1][0]) * dv[1],
                row[2] - (px - a[2][0]) * dv[2],
            ];
            let low = if e[1] < e[0] { e[1] } else { e[0] };
            let low = if e[2] < low { e[2] } else { low };
            let inv = (e[0] * iz[0] + e[1] * iz[1] + e[2] * iz[2]) * inv_area;
            let v = if low >= 0.0 { inv } else { 0.0 };
            if let Some(slot) = out.get_mut(x) {
                let s = *slot;
                *slot = if v > s { v } else { s };
            }
        }
    };
    if wa == wb {
        let sel = first & last;
        for y in y0..=y1 {
            let m = mask.bits.get(y * mask.words + wa).copied().unwrap_or(0) & sel;
            if m != 0 {
                row_pixels(y, m, wa);
            }
        }
    } else {
        for y in y0..=y1 {
            for k in wa..=wb {
                let mut m = mask.bits.get(y * mask.words + k).copied().unwrap_or(0);
                if k == wa {
                    m &= first;
                }
                if k == wb {
                    m &= last;
                }
                if m != 0 {
                    row_pixels(y, m, k);
                }
            }
        }
    }
}
