//! The triangle set-up of pass 1 ([`super::pass1`]), [`LANES`] range-image quads at a time:
//! for one of the two triangles of each quad, the reference's culling (outcodes, range
//! ratio, bounding-box extent, empty box, degenerate area), the clipped box and the `1/z`
//! bound of [`setup`], computed branch-free over the lanes (vectorised; AVX2 on the path of
//! [`geloc_core::simd::dispatch`]) with the same arithmetic, so the same values
//! (`lanes_equal_the_scalar_setup` in the tests). [`setup`] is the per-triangle form (the
//! definition, used by the tests).

#[cfg(test)]
use super::Setup;
use crate::formats::waymo_camera::{OUT_BEHIND, SURFACE_RANGE_RATIO};

/// Quads per block.
pub(super) const LANES: usize = 32;

/// One range-image row of a block of quads, corners in columns: `LANES + 1` of them (the
/// quads' left corners, then the right corner of the last quad), as structure of arrays.
/// A corner without a point in front has [`OUT_BEHIND`] in `code` (its other values are
/// not used).
#[derive(Debug, Clone, Copy)]
pub(super) struct RowCorners {
    /// Pixel column `u` of the corner's point.
    pub(super) u: [f64; LANES + 1],
    /// Pixel row `v`.
    pub(super) v: [f64; LANES + 1],
    /// `1 / z`.
    pub(super) iz: [f64; LANES + 1],
    /// Lidar range of the return.
    pub(super) rng: [f32; LANES + 1],
    /// Outcode of the point.
    pub(super) code: [u8; LANES + 1],
    /// Index of the point.
    pub(super) idx: [u32; LANES + 1],
}

impl Default for RowCorners {
    fn default() -> Self {
        RowCorners {
            u: [0.0; LANES + 1],
            v: [0.0; LANES + 1],
            iz: [0.0; LANES + 1],
            rng: [0.0; LANES + 1],
            code: [OUT_BEHIND; LANES + 1],
            idx: [0; LANES + 1],
        }
    }
}

/// The corners `(a, b, c)` of one triangle per lane: each a row and a column offset (lane
/// `k` uses column `k + offset` of its row).
pub(super) type Corners<'a> = [(&'a RowCorners, usize); 3];

/// Per lane: whether [`setup`] keeps the triangle, its clipped box `[x0, x1, y0, y1]` (as
/// floats, integral where kept) and its bound.
#[derive(Debug, Clone, Copy)]
pub(super) struct LaneSetup {
    pub(super) keep: [bool; LANES],
    pub(super) bbox: [[f64; LANES]; 4],
    pub(super) bound: [f64; LANES],
}

impl Default for LaneSetup {
    fn default() -> Self {
        LaneSetup { keep: [false; LANES], bbox: [[0.0; LANES]; 4], bound: [0.0; LANES] }
    }
}

/// `x.ceil()` and `x.floor()` of a finite `x` (the sign of a zero aside), without a rounding
/// instruction or a conversion to integers, so that a lane loop vectorises on every path:
/// `(|x| + 2^52) - 2^52` is `|x|` rounded to an integer (exact arithmetic below `2^52`; at
/// and above, `x` is an integer already and is kept), then moved up or down by one.
#[inline(always)]
fn ceil_floor(x: f64) -> (f64, f64) {
    const BIG: f64 = 4_503_599_627_370_496.0;
    let a = x.abs();
    let r = if a < BIG { ((a + BIG) - BIG).copysign(x) } else { x };
    (if r < x { r + 1.0 } else { r }, if r > x { r - 1.0 } else { r })
}

/// The triangle of corners `t` (one per lane) set up for a `w x h` image: [`setup`] of each
/// lane's `[(u, v, 1/z)]`, after the culling of [`crate::formats::waymo_camera::quad_triangles`]
/// (a corner behind, all three corners beyond one side, ranges spread by more than
/// [`SURFACE_RANGE_RATIO`]).
#[inline(always)]
pub(super) fn setup_lanes(
    t: Corners<'_>,
    w: usize,
    h: usize,
    max_extent: f64,
    out: &mut LaneSetup,
) {
    let (wm, hm) = (w as f64 - 1.0, h as f64 - 1.0);
    let [(ra, oa), (rb, ob), (rc, oc)] = t;
    let (oa, ob, oc) = (oa.min(1), ob.min(1), oc.min(1));
    let LaneSetup { keep, bbox, bound } = out;
    let [bx0, bx1, by0, by1] = bbox;
    for k in 0..LANES {
        let (ca, cb, cc) = (ra.code[k + oa], rb.code[k + ob], rc.code[k + oc]);
        let code_ok = ((ca | cb | cc) & OUT_BEHIND == 0) & (ca & cb & cc == 0);
        let (ga, gb, gc) = (ra.rng[k + oa], rb.rng[k + ob], rc.rng[k + oc]);
        let (lo, hi) = (ga.min(gb).min(gc), ga.max(gb).max(gc));
        let spread = hi > lo * SURFACE_RANGE_RATIO;
        let (ia, ib, ic) = (k + oa, k + ob, k + oc);
        let v = set_up(
            [
                [ra.u[ia], ra.v[ia], ra.iz[ia]],
                [rb.u[ib], rb.v[ib], rb.iz[ib]],
                [rc.u[ic], rc.v[ic], rc.iz[ic]],
            ],
            (wm, hm),
            max_extent,
        );
        keep[k] = code_ok & !spread & v.0;
        [bx0[k], bx1[k], by0[k], by1[k]] = v.1;
        bound[k] = v.2;
    }
}

/// The smallest of three values by plain compares (selects, so the lane loops stay
/// branch-free; with a NaN argument it returns what those compares give, not `f64::min`'s
/// answer, in the lanes and in the reference alike).
#[inline(always)]
fn min3(a: f64, b: f64, c: f64) -> f64 {
    let m = if b < a { b } else { a };
    if c < m {
        c
    } else {
        m
    }
}

/// The largest of three values by plain compares, as [`min3`].
#[inline(always)]
fn max3(a: f64, b: f64, c: f64) -> f64 {
    let m = if b > a { b } else { a };
    if c > m {
        c
    } else {
        m
    }
}

/// The branch-free body of [`setup`] (the image's last column and row `(wm, hm)`): whether
/// it keeps the triangle, its box and its bound.
#[inline(always)]
fn set_up(t: [[f64; 3]; 3], (wm, hm): (f64, f64), max_extent: f64) -> (bool, [f64; 4], f64) {
    let sum = t[0][0] + t[0][1] + t[1][0] + t[1][1] + t[2][0] + t[2][1];
    let (umin, umax) = (min3(t[0][0], t[1][0], t[2][0]), max3(t[0][0], t[1][0], t[2][0]));
    let (vmin, vmax) = (min3(t[0][1], t[1][1], t[2][1]), max3(t[0][1], t[1][1], t[2][1]));
    let large = (umax - umin > max_extent) | (vmax - vmin > max_extent);
    let clamp = |lo: f64, hi: f64, m: f64| {
        let lo = if lo > 0.0 { lo } else { 0.0 };
        (lo, if hi < m { hi } else { m })
    };
    let (x0, x1) = clamp(ceil_floor(umin).0, ceil_floor(umax).1, wm);
    let (y0, y1) = clamp(ceil_floor(vmin).0, ceil_floor(vmax).1, hm);
    let empty = (x0 > x1) | (y0 > y1);
    let area =
        (t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]);
    let flat = area.abs() < 1e-12;
    let e = if umax - umin > vmax - vmin { umax - umin } else { vmax - vmin } + 1.0;
    let top = max3(t[0][2], t[1][2], t[2][2]);
    let finite_iz = t[0][2].is_finite() & t[1][2].is_finite() & t[2][2].is_finite();
    let bound = if !top.is_finite() || !finite_iz {
        f64::INFINITY
    } else if top > 0.0 {
        top * (1.0 + 64.0 * e * e * f64::EPSILON / area.abs() + 1e-9)
    } else {
        0.0
    };
    (sum.is_finite() & !large & !empty & !flat, [x0, x1, y0, y1], bound)
}

/// The culling of `waymo_camera::raster` (a triangle it draws nothing of gives `None`), its
/// clipped bounding box, and an upper bound of the `1/z` values it draws.
#[cfg(test)]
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
    let (umin, umax) = (min3(t[0][0], t[1][0], t[2][0]), max3(t[0][0], t[1][0], t[2][0]));
    let (vmin, vmax) = (min3(t[0][1], t[1][1], t[2][1]), max3(t[0][1], t[1][1], t[2][1]));
    if umax - umin > max_extent || vmax - vmin > max_extent {
        return None;
    }
    let clamp = |lo: f64, hi: f64, m: f64| {
        let lo = if lo > 0.0 { lo } else { 0.0 };
        (lo, if hi < m { hi } else { m })
    };
    let (x0, x1) = clamp(
        crate::formats::waymo_camera::ceil(umin),
        crate::formats::waymo_camera::floor(umax),
        w as f64 - 1.0,
    );
    let (y0, y1) = clamp(
        crate::formats::waymo_camera::ceil(vmin),
        crate::formats::waymo_camera::floor(vmax),
        h as f64 - 1.0,
    );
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

#[cfg(test)]
mod tests {
    use super::super::tests::{triangle, Rng};
    use super::*;
    use crate::formats::waymo_camera::{OUT_LEFT, OUT_TOP};

    #[test]
    fn lanes_equal_the_scalar_setup() {
        let mut r = Rng(13);
        let (w, h) = (70usize, 45usize);
        let max_extent = 9.0;
        let (mut kept, mut culled) = (0, 0);
        for _ in 0..400 {
            let mut rows = [RowCorners::default(); 3];
            let mut want = Vec::new();
            for k in 0..LANES {
                let t = triangle(&mut r, w as f64, h as f64);
                // Outcodes and ranges: mostly drawable, some behind, sharing a side, spread.
                let kind = (r.next() * 8.0) as usize;
                let codes = match kind {
                    0 => [OUT_BEHIND, 0, 0],
                    1 => [OUT_LEFT, OUT_LEFT | OUT_TOP, OUT_LEFT],
                    2 => [OUT_LEFT, 0, OUT_TOP],
                    _ => [0, 0, 0],
                };
                let rng = if kind == 3 { [10.0, 11.5, 10.2] } else { [10.0, 10.9, 10.1] };
                for (c, row) in rows.iter_mut().enumerate() {
                    (row.u[k], row.v[k], row.iz[k]) = (t[c][0], t[c][1], t[c][2]);
                    (row.code[k], row.rng[k]) = (codes[c], rng[c]);
                }
                let culls = (codes[0] | codes[1] | codes[2]) & OUT_BEHIND != 0
                    || codes[0] & codes[1] & codes[2] != 0
                    || kind == 3;
                want.push(if culls { None } else { setup(t, w, h, max_extent) });
            }
            let corners = [(&rows[0], 0), (&rows[1], 0), (&rows[2], 0)];
            let mut out = LaneSetup::default();
            setup_lanes(corners, w, h, max_extent, &mut out);
            // The AVX2 and AVX-512 paths (where the CPU has them) give the same lanes.
            let bits = |s: &LaneSetup| {
                let b = s.bbox.iter().flatten().chain(&s.bound);
                b.map(|v| v.to_bits()).collect::<Vec<_>>()
            };
            let (mut wide, mut wide512) = (LaneSetup::default(), LaneSetup::default());
            let run = |o: &mut LaneSetup| setup_lanes(corners, w, h, max_extent, o);
            if geloc_core::simd::force_wide(|| run(&mut wide)).is_some() {
                assert_eq!(wide.keep, out.keep);
                assert_eq!(bits(&wide), bits(&out));
            }
            if geloc_core::simd::force_wide512(|| run(&mut wide512)).is_some() {
                assert_eq!(wide512.keep, out.keep);
                assert_eq!(bits(&wide512), bits(&out));
            }
            for (k, want) in want.iter().enumerate() {
                assert_eq!(out.keep[k], want.is_some(), "lane {k}");
                let Some(s) = want else {
                    culled += 1;
                    continue;
                };
                let bbox = [0, 1, 2, 3].map(|c| out.bbox[c][k] as usize);
                assert_eq!(bbox, s.bbox, "lane {k}");
                assert_eq!(out.bound[k].to_bits(), s.bound.to_bits(), "lane {k}");
                kept += 1;
            }
        }
        assert!(kept > 800 && culled > 3000, "{kept} {culled}");
    }

    #[test]
    fn exact_ceil_and_floor() {
        let mut seed = 9u64;
        let mut vals =
            vec![0.0, -0.0, 0.5, -0.5, 2.5, -2.5, 4503599627370495.5, -4503599627370495.5];
        vals.extend([4503599627370496.0, 9007199254740993.0, 1e300, -1e300, 1e-300, -1e-300]);
        for n in 0..20000 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let f = (seed >> 11) as f64 / (1u64 << 53) as f64;
            vals.push(match n % 3 {
                0 => (f - 0.5) * 4000.0,
                1 => ((f - 0.5) * 4000.0).round() + [0.0, 0.5, -0.5][n % 2],
                _ => (f - 0.5) * 2f64.powi(n as i32 % 70),
            });
        }
        for x in vals {
            let (c, f) = ceil_floor(x);
            assert_eq!((c, f), (x.ceil(), x.floor()), "{x}");
        }
    }
}
