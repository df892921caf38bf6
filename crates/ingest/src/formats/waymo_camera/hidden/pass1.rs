//! Pass 1 of [`super::remove_hidden_points`]: every triangle the reference draws, set up once
//! (its clipped box and an upper bound of its `1/z`), kept as its point indices and box, and
//! the per-tile bounds of the `1/z` the triangles can write.

use super::{HiddenScratch, Quad, Setup, Triangle, TILE};
use crate::formats::waymo_camera::{self, quad_triangles, CameraProjection, OUT_BEHIND};
use crate::formats::waymo_lidar::{LidarPoints, RangeGrid};

/// Fills `scratch`'s tile bounds, triangles and quads for a `w x h` camera (`w`, `h` fit in
/// `u32`).
pub(super) fn bound_tiles(
    lidar: &LidarPoints,
    proj: &CameraProjection,
    w: usize,
    h: usize,
    scratch: &mut HiddenScratch,
) {
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let max_extent = (w.max(h) as f64 / 8.0).max(4.0);
    let HiddenScratch { codes, tile_bound, tris, quads, .. } = &mut *scratch;
    tile_bound.clear();
    tile_bound.resize(tw * th, 0.0);
    tris.clear();
    quads.clear();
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
}

/// Calls `f` with the outcodes and cells of every range-image quad of one grid (corners
/// `(i, j)`, `(i, j+1)`, `(i+1, j)`, `(i+1, j+1)`, columns wrapping around) in the order of
/// [`crate::formats::waymo_camera::surface_from_projection`], except the quads whose four corners share an outcode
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

/// The culling of `waymo_camera::raster` (a triangle it draws nothing of gives `None`), its
/// clipped bounding box, and an upper bound of the `1/z` values it draws.
#[inline(always)]
pub(super) fn setup(t: [[f64; 3]; 3], w: usize, h: usize, max_extent: f64) -> Option<Setup> {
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
    let (x0, x1) = clamp(waymo_camera::ceil(umin), waymo_camera::floor(umax), w as f64 - 1.0);
    let (y0, y1) = clamp(waymo_camera::ceil(vmin), waymo_camera::floor(vmax), h as f64 - 1.0);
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
