//! Pass 1 of [`super::remove_hidden_points`]: every triangle the reference draws, set up once
//! (its clipped box and an upper bound of its `1/z`), kept as its point indices and box, and
//! the per-tile bounds of the `1/z` the triangles can write.
//!
//! The quads of a grid are visited in the order of
//! [`crate::formats::waymo_camera::surface_from_projection`] (rows, then columns wrapping
//! around), [`LANES`] at a time: a block whose quads all have four corners sharing an
//! outcode bit (no triangle drawn) is skipped after a byte-wise AND of two rows of outcodes
//! (which the compiler vectorises); for the others the corners are gathered into
//! [`RowCorners`] and both triangles of every quad (`[0, 1, 2]` and `[1, 3, 2]` of corners
//! `(i, j)`, `(i, j+1)`, `(i+1, j)`, `(i+1, j+1)`, the rule of
//! [`crate::formats::waymo_camera::quad_triangles`]) are set up lane-wise
//! ([`setup_lanes`]); the kept ones are recorded in quad order.

use super::lanes::{setup_lanes, LaneSetup, RowCorners, LANES};
use super::{HiddenScratch, Quad, Triangle, TILE};
use crate::formats::waymo_camera::{CameraProjection, OUT_BEHIND};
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
    let (mut top, mut bot) = (RowCorners::default(), RowCorners::default());
    let (mut s1, mut s2) = (LaneSetup::default(), LaneSetup::default());
    for g in &lidar.grids {
        grid_blocks(g, proj, codes, |i, j0, n| {
            gather(g, proj, i, j0, n, &mut top);
            gather(g, proj, i + 1, j0, n, &mut bot);
            geloc_core::simd::dispatch(
                #[inline(always)]
                || {
                    setup_lanes([(&top, 0), (&top, 1), (&bot, 0)], w, h, max_extent, &mut s1);
                    setup_lanes([(&top, 1), (&bot, 1), (&bot, 0)], w, h, max_extent, &mut s2);
                },
            );
            for k in 0..n.min(LANES) {
                let first = tris.len();
                // The union of the drawn triangles' boxes and the largest of their bounds:
                // a bound over a superset of each triangle's tiles stays a bound.
                let (mut u, mut bound) = ([usize::MAX, 0, usize::MAX, 0], 0.0f64);
                let corners = [
                    (&s1, [top.idx[k], top.idx[k + 1], bot.idx[k]]),
                    (&s2, [top.idx[k + 1], bot.idx[k + 1], bot.idx[k]]),
                ];
                for (s, idx) in corners {
                    if !s.keep[k] {
                        continue;
                    }
                    // The box is in `[0, W-1] x [0, H-1]`: through `i64` is the same integer.
                    let b = &s.bbox;
                    let [x0, x1, y0, y1] =
                        [b[0][k], b[1][k], b[2][k], b[3][k]].map(|c| c as i64 as usize);
                    u = [u[0].min(x0), u[1].max(x1), u[2].min(y0), u[3].max(y1)];
                    bound = if s.bound[k] > bound { s.bound[k] } else { bound };
                    tris.push(Triangle { idx, bbox: [x0, x1, y0, y1].map(|v| v as u32) });
                }
                let kept = tris.len() - first;
                if kept == 0 {
                    continue;
                }
                let [x0, x1, y0, y1] = u;
                for ty in y0 / TILE..=y1 / TILE {
                    let row = tile_bound.get_mut(ty * tw + x0 / TILE..=ty * tw + x1 / TILE);
                    for b in row.unwrap_or(&mut []) {
                        *b = if bound > *b { bound } else { *b };
                    }
                }
                quads.push(Quad { first, n: kept as u8, bbox: u.map(|v| v as u32) });
            }
        });
    }
}

/// Fills `row` with the corners of row `i` of `g`, columns `j0 ..= j0 + n` (wrapping
/// around; `n <= LANES`), and marks the columns after them as having no point.
#[inline(always)]
fn gather(
    g: &RangeGrid,
    proj: &CameraProjection,
    i: usize,
    j0: usize,
    n: usize,
    row: &mut RowCorners,
) {
    let gw = g.width;
    row.code = [OUT_BEHIND; LANES + 1];
    for c in 0..=n.min(LANES) {
        let j = if j0 + c >= gw { j0 + c - gw } else { j0 + c };
        let cell = if j < gw { g.cells.get(i * gw + j).copied().flatten() } else { None };
        let Some((p, r)) = cell else { continue };
        let (Some(&code), Some(&[u, v, iz])) =
            (proj.code.get(p as usize), proj.uvi.get(p as usize))
        else {
            continue;
        };
        (row.u[c], row.v[c], row.iz[c], row.rng[c], row.code[c], row.idx[c]) =
            (u, v, iz, r, code, p);
    }
}

/// Calls `f(i, j0, n)` for the blocks of [`LANES`] quads (row pair `i`, `i + 1`; quads
/// `j0 .. j0 + n`) of one grid that hold a quad whose four corners share no outcode bit, in
/// order.
#[inline(always)]
fn grid_blocks(
    g: &RangeGrid,
    proj: &CameraProjection,
    codes: &mut [Vec<u8>; 3],
    mut f: impl FnMut(usize, usize, usize),
) {
    let gw = g.width;
    if gw == 0 || g.height < 2 {
        return;
    }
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
        for (block, ands) in quad_and.chunks(LANES).enumerate() {
            if ands.iter().fold(u8::MAX, |m, &a| m.min(a)) != 0 {
                continue;
            }
            f(i, block * LANES, ands.len());
        }
    }
}
