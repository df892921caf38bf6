//! The fast path of hidden-point removal: [`remove_hidden_points`] returns exactly what
//! `remove_hidden(depth, &surface_from_projection(lidar, proj))` returns (same depth map,
//! bit for bit, same count), computing the lidar surface only where it can matter.
//!
//! Why it is the same:
//! * The triangles are enumerated with the reference's culling rules (outcodes, range ratio,
//!   bounding-box extent, degenerate area), which are pure predicates of each triangle, and
//!   drawn with its arithmetic (same edge functions, same `1/z` interpolation, same `max`;
//!   see [`draw`] for the two exact rewrites), so every pixel drawn holds the reference's
//!   largest `1/z`.
//! * The reference's surface value at a pixel is `(1 / q) as f32` (infinite where `q <= 0`,
//!   no triangle), and a depth is tested against the *largest* surface value of its 3x3
//!   neighbourhood (clipped by the image border). `(1 / q) as f32` is non-increasing in `q`
//!   (both roundings are monotone), so that largest value is the one of the *smallest* `q` of
//!   the neighbourhood, and it is infinite exactly when some neighbour has `q <= 0`. So one
//!   division per depth pixel is needed, and the test is the reference's.
//! * Pass 1 sets up every triangle once and keeps, per tile of [`TILE`]² pixels, the largest
//!   of the upper bounds of the `1/z` the triangles touching the tile can write (its corners'
//!   largest `1/z`, widened by a rigorous rounding margin, [`setup`]). A depth whose own
//!   pixel's bound already keeps it ([`visible_by_bound`]: the test is monotone in `q`, and the
//!   smallest `q` of the neighbourhood is at most the pixel's own) is left as it is: most
//!   depths lie on the surface they helped build.
//! * Pass 2 computes the exact surface only in the 3x3 neighbourhoods of the remaining
//!   depths: those pixels form a mask (one bit per pixel, 64 to a word), triangles without a
//!   masked pixel are skipped before set-up, and the others are drawn at masked pixels only.
//!   Pass 1 keeps each drawn triangle as its three point indices and its box (28 bytes, not
//!   its 72 bytes of corners): pass 2 reads the corners' `(u, v, 1/z)` again from the
//!   projection only for triangles with a masked pixel (the same values, so the same result).
//!   The enumeration, [`setup`] and the per-triangle work are inlined into one loop.
//!
//! The `1/z` buffer, the masks, bounds and triangles live in a [`HiddenScratch`] reused from
//! view to view: only masked pixels are reset, written and read, so no full-image buffer is
//! cleared per view.

use geloc_core::DepthMap;

use super::{quad_triangles, CameraProjection, OUT_BEHIND, VISIBILITY_SLACK, VISIBILITY_SLACK_M};
use crate::formats::waymo_lidar::{LidarPoints, RangeGrid};

/// Buffers of [`remove_hidden_points`], kept between calls (any image size).
#[derive(Debug, Clone, Default)]
pub struct HiddenScratch {
    /// Largest `1/z` per pixel, valid at masked pixels only.
    inv: Vec<f64>,
    /// One bit per pixel with a depth, rows of `words` words.
    depth_bits: Vec<u64>,
    /// The depth bits dilated by one pixel horizontally.
    wide: Vec<u64>,
    /// The pixels whose surface is read (`wide` dilated by one row).
    need: Vec<u64>,
    /// Outcodes of two range-image rows and the AND of each quad's four.
    codes: [Vec<u8>; 3],
    /// Per tile of [`TILE`] x [`TILE`] pixels: an upper bound of the surface's `1/z` there.
    tile_bound: Vec<f64>,
    /// The triangles that pass the reference's culling: corners and clipped bounding box.
    tris: Vec<Triangle>,
    /// Per range-image quad with a drawn triangle: its triangles in `tris` and their box.
    quads: Vec<Quad>,
}

/// The one or two drawn triangles of a range-image quad: `tris[first..first + n]` and the
/// union of their boxes (checked against the mask before either triangle's own box).
#[derive(Debug, Clone, Copy)]
struct Quad {
    first: usize,
    n: u8,
    bbox: [u32; 4],
}

/// Tile side (pixels) of the per-tile bounds.
const TILE: usize = 4;

/// What [`setup`] finds out about a triangle that [`super::raster`] would draw into: its
/// bounding box `[x0, x1, y0, y1]` (pixels, clipped to the image, inclusive) and an upper
/// bound of every `1/z` it writes.
#[derive(Debug, Clone, Copy)]
struct Setup {
    bbox: [usize; 4],
    bound: f64,
}

/// A triangle kept for pass 2: its corners' point indices (into the projection, whose
/// `(u, v, 1/z)` are read again only if the triangle has a masked pixel) and its bounding box
/// (as in [`Setup`]). 28 bytes instead of the 72 of its corners.
#[derive(Debug, Clone, Copy)]
struct Triangle {
    idx: [u32; 3],
    bbox: [u32; 4],
}

/// Zeroes the depths of `depth` hidden behind the lidar surface of `lidar` seen through
/// `proj` (the projection of `lidar.points` into the camera of `depth`); returns how many were
/// removed. Equal to `remove_hidden(depth, &surface_from_projection(lidar, proj))` (see the
/// module doc); a `proj` of another size removes nothing.
pub fn remove_hidden_points(
    depth: &mut DepthMap,
    lidar: &LidarPoints,
    proj: &CameraProjection,
    scratch: &mut HiddenScratch,
) -> usize {
    let (w, h) = (depth.width(), depth.height());
    if (w, h) != (proj.width, proj.height) || w == 0 || h == 0 {
        return 0;
    }
    let words = w.div_ceil(64);
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let max_extent = (w.max(h) as f64 / 8.0).max(4.0);
    // Pass 1: the drawn triangles and, per tile, a bound of the `1/z` they can write there.
    let HiddenScratch { codes, tile_bound, tris, quads, .. } = &mut *scratch;
    tile_bound.clear();
    tile_bound.resize(tw * th, 0.0);
    tris.clear();
    quads.clear();
    // The image fits the `u32` box coordinates (a depth map holds fewer than 2^32 pixels).
    let (Ok(_), Ok(_)) = (u32::try_from(w), u32::try_from(h)) else { return 0 };
    for g in &lidar.grids {
        grid_quads(
            g,
            proj,
            codes,
            #[inline(always)]
            |cq, quad| {
                let first = tris.len();
                // The union of the drawn triangles' boxes and the largest of their bounds:
                // a bound over a superset of each triangle's tiles stays a bound.
                let (mut u, mut bound) = ([usize::MAX, 0, usize::MAX, 0], 0.0f64);
                quad_triangles(
                    cq,
                    quad,
                    proj,
                    #[inline(always)]
                    |idx, t| {
                        let Some(s) = setup(t, w, h, max_extent) else { return };
                        let [x0, x1, y0, y1] = s.bbox;
                        u = [u[0].min(x0), u[1].max(x1), u[2].min(y0), u[3].max(y1)];
                        bound = if s.bound > bound { s.bound } else { bound };
                        tris.push(Triangle { idx, bbox: s.bbox.map(|v| v as u32) });
                    },
                );
                let n = tris.len() - first;
                if n == 0 {
                    return;
                }
                let [x0, x1, y0, y1] = u;
                for ty in y0 / TILE..=y1 / TILE {
                    let row = tile_bound.get_mut(ty * tw + x0 / TILE..=ty * tw + x1 / TILE);
                    for b in row.unwrap_or(&mut []) {
                        *b = if bound > *b { bound } else { *b };
                    }
                }
                quads.push(Quad { first, n: n as u8, bbox: u.map(|v| v as u32) });
            },
        );
    }
    // Pass 2: only the depths the bounds leave undecided need the exact surface around them.
    mark_needed(depth.data(), w, h, scratch);
    let HiddenScratch { inv, need, depth_bits, tris, quads, .. } = &mut *scratch;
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
fn mark_needed(data: &[f32], w: usize, h: usize, s: &mut HiddenScratch) {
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
struct Mask<'a> {
    bits: &'a [u64],
    words: usize,
    w: usize,
}

/// Calls `f` with the outcodes and cells of every range-image quad of one grid (corners
/// `(i, j)`, `(i, j+1)`, `(i+1, j)`, `(i+1, j+1)`, columns wrapping around) in the order of
/// [`super::surface_from_projection`], except the quads whose four corners share an outcode
/// bit (no triangle of theirs is drawn): those are found a row at a time (a byte-wise AND the
/// compiler vectorises) and skipped in blocks. `f` gets the triangles with [`quad_triangles`],
/// the rule the reference uses.
#[inline(always)]
fn grid_quads(
    g: &RangeGrid,
    proj: &CameraProjection,
    codes: &mut [Vec<u8>; 3],
    mut f: impl FnMut([u8; 4], [Option<(u32, f32)>; 4]),
) {
    let gw = g.width;
    if gw == 0 || g.height < 2 {
        return;
    }
    let cell = |i: usize, j: usize| g.cells.get(i * gw + j).copied().flatten();
    let fill = |row: &mut Vec<u8>, i: usize| {
        row.clear();
        let cells = g.cells.get(i * gw..(i + 1) * gw).unwrap_or(&[]);
        row.extend(cells.iter().map(|c| match *c {
            Some((p, _)) => proj.code.get(p as usize).copied().unwrap_or(OUT_BEHIND),
            None => OUT_BEHIND,
        }));
        // A short grid (fewer cells than `height x width`): its missing cells have no point.
        row.resize(gw, OUT_BEHIND);
    };
    let [c0, c1, quad_and] = codes;
    fill(c1, 0);
    for i in 0..g.height - 1 {
        std::mem::swap(c0, c1);
        fill(c1, i + 1);
        // Per quad (i, j): the AND of its corners' outcodes (non-zero: no triangle drawn).
        quad_and.clear();
        quad_and.extend(
            c0.iter()
                .zip(&c0[1..])
                .zip(c1.iter().zip(&c1[1..]))
                .map(|((a, b), (c, d))| a & b & c & d),
        );
        quad_and.push(c0[gw - 1] & c0[0] & c1[gw - 1] & c1[0]);
        for (block, ands) in quad_and.chunks(32).enumerate() {
            if ands.iter().fold(u8::MAX, |m, &a| m.min(a)) != 0 {
                continue;
            }
            for (n, _) in ands.iter().enumerate().filter(|(_, &a)| a == 0) {
                let j = block * 32 + n;
                let jn = if j + 1 == gw { 0 } else { j + 1 };
                let cq = [c0[j], c0[jn], c1[j], c1[jn]];
                let quad = [cell(i, j), cell(i, jn), cell(i + 1, j), cell(i + 1, jn)];
                f(cq, quad);
            }
        }
    }
}

/// The culling of [`super::raster`] (a triangle it draws nothing of gives `None`), its
/// clipped bounding box, and an upper bound of the `1/z` values it draws.
#[inline(always)]
fn setup(t: [[f64; 3]; 3], w: usize, h: usize, max_extent: f64) -> Option<Setup> {
    // A corner with a non-finite `u` or `v` draws nothing in the reference: an infinite one
    // makes the bounding box fail its tests, a NaN one fails every pixel's coverage test
    // (its edge functions are NaN). The sum below is non-finite for those, and also when it
    // overflows (a coordinate beyond ~1e307: such a box is off the image or too large, so the
    // triangle draws nothing either). With finite corners `f64::min`/`max` are plain compares.
    let sum = t[0][0] + t[0][1] + t[1][0] + t[1][1] + t[2][0] + t[2][1];
    if !sum.is_finite() {
        return None;
    }
    let min3 = |a: f64, b: f64, c: f64| {
        let m = if b < a { b } else { a };
        if c < m {
            c
        } else {
            m
        }
    };
    let max3 = |a: f64, b: f64, c: f64| {
        let m = if b > a { b } else { a };
        if c > m {
            c
        } else {
            m
        }
    };
    let (umin, umax) = (min3(t[0][0], t[1][0], t[2][0]), max3(t[0][0], t[1][0], t[2][0]));
    let (vmin, vmax) = (min3(t[0][1], t[1][1], t[2][1]), max3(t[0][1], t[1][1], t[2][1]));
    if umax - umin > max_extent || vmax - vmin > max_extent {
        return None;
    }
    let clamp = |lo: f64, hi: f64, m: f64| {
        let lo = if lo > 0.0 { lo } else { 0.0 };
        (lo, if hi < m { hi } else { m })
    };
    let (x0, x1) = clamp(super::ceil(umin), super::floor(umax), w as f64 - 1.0);
    let (y0, y1) = clamp(super::ceil(vmin), super::floor(vmax), h as f64 - 1.0);
    if x0 > x1 || y0 > y1 {
        return None;
    }
    let area =
        (t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]);
    if area.abs() < 1e-12 {
        return None;
    }
    // Where covered, the drawn value is `Σ b_k iz_k` with computed barycentrics `b_k >= 0`
    // summing to 1 up to rounding: with every `|du|, |dv|, |px - u|, |py - v| <= e` (the
    // box extent, plus 1 for its own rounding), each edge function is off by at most
    // `4 e² ε` and the area by as much, so the value is at most
    // `max iz · (1 + 16 e² ε / |area|) (1 + 6 ε)`; the bound below has a wide margin over
    // that (and stays rigorous, if weak, for thin triangles).
    let e = if umax - umin > vmax - vmin { umax - umin } else { vmax - vmin } + 1.0;
    let top = max3(t[0][2], t[1][2], t[2][2]);
    let bound = if !top.is_finite() || !t.iter().all(|c| c[2].is_finite()) {
        f64::INFINITY
    } else if top > 0.0 {
        top * (1.0 + 64.0 * e * e * f64::EPSILON / area.abs() + 1e-9)
    } else {
        0.0
    };
    // The box is in `[0, W-1] x [0, H-1]`: through `i64` is the same integer, cheaper.
    let ix = |v: f64| v as i64 as usize;
    Some(Setup { bbox: [ix(x0), ix(x1), ix(y0), ix(y1)], bound })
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

/// [`setup`] then [`draw`].
#[cfg(test)]
fn raster_masked(inv_buf: &mut [f64], mask: &Mask<'_>, h: usize, t: [[f64; 3]; 3], ext: f64) {
    if let Some(s) = setup(t, mask.w, h, ext) {
        if any_masked(mask, s.bbox) {
            draw(inv_buf, mask, s.bbox, t);
        }
    }
}

/// Whether the bounding box `[x0, x1, y0, y1]` of a [`setup`] triangle holds a masked pixel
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

/// Draws a [`setup`] triangle `t` with bounding box `bbox`: [`super::raster`] at the masked pixels of the box only, with the same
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

#[cfg(test)]
mod tests {
    use super::super::{
        project_depth, project_points, raster, remove_hidden, surface_from_projection,
    };
    use super::*;
    use geloc_core::{Intrinsics, WorldFromCam};
    use nalgebra::Point3;

    /// splitmix64 in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    /// A random screen triangle `(u, v, 1/z)`: general, on integer (pixel-centre) coordinates
    /// so edges run through pixel centres, degenerate (collinear or repeated corners),
    /// off-screen, huge (in pixels, or coordinates near `f64::MAX`), or with a NaN or
    /// infinite corner.
    fn triangle(r: &mut Rng, w: f64, h: f64) -> [[f64; 3]; 3] {
        let kind = (r.next() * 9.0) as usize;
        let corner = |r: &mut Rng| {
            let (u, v) = (r.range(-3.0, w + 3.0), r.range(-3.0, h + 3.0));
            [u, v, r.range(0.01, 2.0)]
        };
        let a = corner(r);
        let mut t = [a, a, a];
        let size = if kind == 4 { 200.0 } else { r.range(0.5, 9.0) };
        for c in &mut t[1..] {
            *c = [a[0] + r.range(-size, size), a[1] + r.range(-size, size), r.range(0.01, 2.0)];
        }
        match kind {
            1 => {
                for c in &mut t {
                    c[0] = c[0].round();
                    c[1] = c[1].round();
                }
            }
            2 => {
                // Collinear: the third corner on the line through the first two.
                let s = r.range(-1.0, 2.0);
                t[2][0] = t[0][0] + s * (t[1][0] - t[0][0]);
                t[2][1] = t[0][1] + s * (t[1][1] - t[0][1]);
            }
            3 => t[2] = t[1],
            5 => {
                for c in &mut t {
                    c[0] += w + 20.0;
                }
            }
            6 => t[1][0] = f64::NAN,
            // Overflowing and infinite coordinates.
            7 => {
                for c in &mut t {
                    c[1] = 1.7e308 - c[1];
                }
            }
            8 => t[2][1] = f64::NEG_INFINITY,
            _ => {}
        }
        t
    }

    #[test]
    fn masked_raster_matches_the_plain_raster_at_masked_pixels() {
        let mut r = Rng(7);
        for (w, h) in [(64usize, 40usize), (100, 30), (130, 7), (5, 3)] {
            let words = w.div_ceil(64);
            let max_extent = (w.max(h) as f64 / 8.0).max(4.0);
            let mut drawn = 0;
            for round in 0..20 {
                let density = [0.05, 0.3, 1.0][round % 3];
                let mut bits = vec![0u64; words * h];
                for y in 0..h {
                    for x in 0..w {
                        if r.next() < density {
                            bits[y * words + x / 64] |= 1 << (x % 64);
                        }
                    }
                }
                let mask = Mask { bits: &bits, words, w };
                let (mut plain, mut fast) = (vec![0.0; w * h], vec![0.0; w * h]);
                for _ in 0..300 {
                    let t = triangle(&mut r, w as f64, h as f64);
                    raster(&mut plain, w, h, t, max_extent);
                    raster_masked(&mut fast, &mask, h, t, max_extent);
                }
                for y in 0..h {
                    for x in 0..w {
                        let i = y * w + x;
                        if bits[y * words + x / 64] >> (x % 64) & 1 == 1 {
                            // Bit for bit, a signed zero counting as 0 (both are "no surface").
                            let bits = |v: f64| if v == 0.0 { 0 } else { v.to_bits() };
                            assert_eq!(bits(plain[i]), bits(fast[i]), "{w}x{h} ({x}, {y})");
                            drawn += usize::from(plain[i] > 0.0);
                        } else {
                            assert_eq!(fast[i], 0.0, "unmasked pixel ({x}, {y}) written");
                        }
                    }
                }
            }
            assert!(drawn > 20, "{w}x{h}: only {drawn} masked pixels covered");
        }
    }

    #[test]
    fn triangle_bound_holds_for_every_drawn_value() {
        let mut r = Rng(5);
        let (w, h) = (48usize, 40usize);
        let max_extent = 12.0;
        let mut checked = 0;
        for n in 0..20000 {
            let mut t = triangle(&mut r, w as f64, h as f64);
            if n % 3 == 0 {
                // Nearly collinear: the third corner a hair off the line through the others.
                let s = r.range(-0.5, 1.5);
                t[2][0] = t[0][0] + s * (t[1][0] - t[0][0]);
                t[2][1] = t[0][1] + s * (t[1][1] - t[0][1]) + r.range(-1e-9, 1e-9);
            }
            let Some(tri) = setup(t, w, h, max_extent) else { continue };
            let mut buf = vec![0.0; w * h];
            raster(&mut buf, w, h, t, max_extent);
            let [x0, x1, y0, y1] = tri.bbox;
            for (i, &v) in buf.iter().enumerate() {
                let (x, y) = (i % w, i / w);
                assert!(v <= tri.bound, "{t:?}: {v} > bound {}", tri.bound);
                if v > 0.0 {
                    assert!((x0..=x1).contains(&x) && (y0..=y1).contains(&y), "outside the box");
                    checked += 1;
                }
            }
        }
        assert!(checked > 10000, "{checked}");
    }

    /// A random lidar sweep in front of an identity camera: a bumpy wall with holes, some
    /// returns pushed far back (depth discontinuities) or behind the camera, and a nearer
    /// occluding patch; plus extra points, so some depths are hidden and some not.
    fn scene(r: &mut Rng, gh: usize, gw: usize) -> (LidarPoints, Vec<Point3<f64>>) {
        let mut points = Vec::new();
        let mut cells = Vec::new();
        for i in 0..gh {
            for j in 0..gw {
                let (s, t) = (j as f64 / gw as f64 - 0.5, i as f64 / gh as f64 - 0.5);
                let mut z = 6.0 + 0.4 * (7.0 * s).sin() + r.range(-0.05, 0.05);
                if (0.1..0.3).contains(&s) && (-0.2..0.1).contains(&t) {
                    z = 3.0;
                }
                match (r.next() * 20.0) as usize {
                    0 => {
                        cells.push(None);
                        continue;
                    }
                    1 => z = 15.0,
                    2 => z = -1.0,
                    _ => {}
                }
                let p = Point3::new(s * 1.6 * z.abs(), t * 1.2 * z.abs(), z);
                cells.push(Some((points.len() as u32, p.coords.norm() as f32)));
                points.push(p);
            }
        }
        let grid = RangeGrid { height: gh, width: gw, cells };
        let mut extra = points.clone();
        for _ in 0..gh * gw {
            let z = r.range(0.05, 20.0);
            extra.push(Point3::new(r.range(-0.8, 0.8) * z, r.range(-0.6, 0.6) * z, z));
        }
        (LidarPoints { points, lasers_used: 1, with_pixel_pose: 0, grids: vec![grid] }, extra)
    }

    #[test]
    fn fast_removal_equals_the_dense_reference() {
        let mut r = Rng(11);
        let mut scratch = HiddenScratch::default();
        let pose = WorldFromCam::identity();
        let mut total_removed = 0;
        for (n, (w, h)) in
            [(96, 64), (64, 48), (130, 70), (40, 30), (96, 64)].into_iter().enumerate()
        {
            let k = Intrinsics::new(
                w as f64 * 0.6,
                w as f64 * 0.6,
                w as f64 / 2.0 - 0.5,
                h as f64 / 2.0,
            )
            .unwrap();
            let (lidar, extra) = scene(&mut r, 10 + 4 * n, 30 + 7 * n);
            let proj = project_points(&lidar.points, &pose, &k, w, h);
            let (depth, filled) = project_depth(&extra, &pose, &k, w, h);
            assert!(filled > 0);
            let mut plain = depth.clone();
            let removed = remove_hidden(&mut plain, &surface_from_projection(&lidar, &proj));
            let mut fast = depth.clone();
            assert_eq!(remove_hidden_points(&mut fast, &lidar, &proj, &mut scratch), removed);
            let bits = |d: &DepthMap| d.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&plain), "{w}x{h}");
            total_removed += removed;
            // A projection of another size removes nothing.
            let other = project_points(&lidar.points, &pose, &k, w + 1, h);
            assert_eq!(remove_hidden_points(&mut fast.clone(), &lidar, &other, &mut scratch), 0);
        }
        assert!(total_removed > 10, "the scenes hide too few points: {total_removed}");
    }
}
