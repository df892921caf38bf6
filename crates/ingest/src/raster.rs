//! A CPU depth rasteriser for triangle meshes (ScanNet++ DSLR depth from the scan mesh, as
//! DUSt3R renders it with pyrender, `SKIP_CULL_FACES`, znear 0.05 m, zfar 20 m).
//!
//! Contract: [`render_depth`] draws every triangle of a mesh into a pinhole camera
//! (OpenCV axes, pixel-centre intrinsics) and returns, per pixel, the z-depth (distance along
//! the optical axis) of the nearest surface seen through the *pixel centre* `(u, v)` (integer
//! coordinates, the centre of the top-left pixel is `(0, 0)`), or 0 where no triangle covers the
//! centre. The maths, all in f64:
//!
//! * vertices go to the camera frame with `cam_from_world`; each triangle is clipped against
//!   the near plane `z = znear` (Sutherland-Hodgman, the clipped polygon fan-triangulated),
//!   then projected, `u = fx x / z + cx`, `v = fy y / z + cy`;
//! * a pixel centre is covered when its three barycentric coordinates (edge functions divided
//!   by the signed area, so both windings count: **no back-face culling**) are all
//!   `>= -1e-12` (pixel centres on a shared edge are drawn by both triangles; the z-buffer
//!   makes the result independent of that);
//! * depth is **perspective-correct**: `1/z` is affine in screen space on a planar triangle,
//!   so `1/z = sum_i b_i / z_i` with the screen-space barycentrics `b_i` is exact;
//! * z-buffer: the smallest z wins; on an exact tie the triangle that comes first in `faces`
//!   wins; fragments with `z > zfar` are discarded (pyrender's far plane).
//!
//! Cost (all of it exact: the output is the one of the plain per-pixel loop above, bit for
//! bit; a unit test compares the two): each barycentric coordinate, evaluated as above, is a
//! monotone function of `u` along a row (every rounded operation in it is monotone), so the
//! covered pixels of a row form one interval; rows of wide triangles find its ends by
//! bisection on each edge and evaluate only the pixels inside, narrow ones scan and stop after
//! the interval. The z-buffer holds the largest accepted `1/z` (the nearest surface: `1/x`
//! rounded is non-increasing, so the depth `1 / max(1/z)` is the smallest `z`) and the far
//! plane is the smallest `1/z` whose rounded reciprocal is `<= zfar`, so no fragment divides.
//! Triangles are clipped without allocating. The rasterising loops and the final `z = 1 / q`
//! pass run on the AVX2 path of `geloc_core::simd::dispatch` (same bits on every path).
//!
//! Per view, each vertex is transformed and (in front of the near plane) projected once; a
//! triangle wholly behind the near plane or wholly beyond one image border (outcodes of its
//! corners) covers no pixel centre and is skipped before any per-triangle work, which on a
//! scan mesh is most of them; a triangle in front of the near plane takes its corners'
//! projections (the operations `clip_project` would do on the same values), the others are
//! clipped. A 1M-triangle room at 1752x1168 renders in 18 ms on one core (47 ms without the
//! culling and buffer reuse; `examples/raster_bench.rs room`).
//!
//! Parallelism: vertices are projected in parallel, triangles set up in parallel chunks (kept
//! in face order), binned into bands of [`BAND_ROWS`] rows in face order, and bands are
//! rasterised in parallel, each band visiting its triangles in face order. Every pixel is
//! therefore a pure function of the input: the output does not depend on the thread count
//! (nor on the order, as the z-buffer keeps the maximum `1/z`). [`RasterScratch`] keeps every
//! buffer from view to view.

use geloc_core::{Intrinsics, WorldFromCam};
use nalgebra::Point3;
use rayon::prelude::*;

/// Rows per band (the unit of parallel work).
pub const BAND_ROWS: usize = 16;

/// Barycentric tolerance for pixel centres on an edge.
const EDGE_EPS: f64 = 1e-12;

/// A pinhole camera to render into.
#[derive(Debug, Clone, Copy)]
pub struct RasterCamera {
    /// Pixel-centre intrinsics (zero skew).
    pub intrinsics: Intrinsics,
    /// Camera-to-world pose, OpenCV axes.
    pub world_from_cam: WorldFromCam,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Near clipping plane (metres of z); must be > 0.
    pub znear: f64,
    /// Far plane: fragments beyond it are discarded.
    pub zfar: f64,
}

/// Errors of [`render_depth`] (bad arguments; the mesh itself is never trusted to be valid).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RasterError {
    /// A face refers to a vertex that does not exist.
    #[error("face {face}: vertex index {index} out of range (mesh has {vertices} vertices)")]
    IndexOutOfRange {
        /// Face number.
        face: usize,
        /// The bad index.
        index: u32,
        /// Vertex count.
        vertices: usize,
    },
    /// The camera's clipping planes or size are unusable.
    #[error("bad raster camera: {0}")]
    BadCamera(String),
}

/// A projected triangle: per corner `(u, v, 1/z)`.
#[derive(Debug, Clone, Copy)]
struct ScreenTri {
    p: [[f64; 3]; 3],
    rows: (usize, usize),
}

/// Renders the z-depth of the mesh (`vertices` in world coordinates, `faces` as vertex index
/// triples) into `cam`; returns `width * height` values, row-major, 0 = no surface.
pub fn render_depth(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    cam: &RasterCamera,
) -> Result<Vec<f32>, RasterError> {
    render_depth_with(vertices, faces, cam, &mut RasterScratch::default())
}

/// The buffers of [`render_depth_with`], reused from view to view: a caller rendering view
/// after view (a ScanNet++ scene) keeps one, so that the per-vertex, per-triangle and
/// per-pixel buffers of several MB are not allocated and faulted in page by page (the kernel
/// zeroing each page) on every view.
#[derive(Debug, Default)]
pub struct RasterScratch {
    /// Per vertex: its projection and outcode.
    screen: Vec<ScreenVertex>,
    /// The projected triangles of each [`FACE_CHUNK`] faces, in face order (kept apart, so
    /// that the parallel pass writes into buffers that keep their capacity).
    tris: Vec<Vec<ScreenTri>>,
    /// Per band: the triangles touching it (chunk, index in it), in face order.
    bins: Vec<Vec<(u32, u32)>>,
    /// Per pixel: the largest accepted 1/z, 0 = none.
    zbuf: Vec<f64>,
}

/// A camera-frame vertex: `(u, v, 1/z)` when in front of the near plane, and its outcode.
#[derive(Debug, Clone, Copy, Default)]
struct ScreenVertex {
    p: [f64; 3],
    code: u8,
}

/// Outcode bits: behind the near plane (no other bit then), or (in front) left of column 0,
/// right of column `w - 1`, above row 0, below row `h - 1`. A triangle whose three corners
/// share a bit covers no pixel centre (see [`render_depth_with`]).
const BEHIND: u8 = 1;
const LEFT: u8 = 2;
const RIGHT: u8 = 4;
const ABOVE: u8 = 8;
const BELOW: u8 = 16;

/// Vertices per parallel work item of the vertex pass.
const VERTEX_CHUNK: usize = 4096;
/// Faces per parallel work item of the triangle pass.
const FACE_CHUNK: usize = 16384;

/// [`render_depth`] with its buffers in `scratch` (any contents; cleared here).
///
/// Each vertex is transformed and, in front of the near plane, projected once per view. A
/// triangle whose corners all lie behind the near plane, or all left of the first column
/// (right of the last, above the first row, below the last) is skipped: it covers no pixel
/// centre (its column or row range is empty), so the output is the one of clipping and
/// drawing it. A triangle in front of the near plane takes its corners' projections, the
/// same operations on the same values as `clip_project` (which clips the others), so the
/// output does not depend on this path either.
pub fn render_depth_with(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    cam: &RasterCamera,
    scratch: &mut RasterScratch,
) -> Result<Vec<f32>, RasterError> {
    let (w, h) = (cam.width, cam.height);
    if !(cam.znear > 0.0 && cam.zfar > cam.znear) || w == 0 || h == 0 {
        return Err(RasterError::BadCamera(format!(
            "{w}x{h}, znear {}, zfar {}",
            cam.znear, cam.zfar
        )));
    }
    if let Some((face, index)) = faces
        .iter()
        .enumerate()
        .find_map(|(i, f)| f.iter().find(|&&ix| ix as usize >= vertices.len()).map(|&ix| (i, ix)))
    {
        return Err(RasterError::IndexOutOfRange { face, index, vertices: vertices.len() });
    }
    let k = cam.intrinsics;
    let znear = cam.znear;
    let cam_from_world = cam.world_from_cam.inverse();
    let RasterScratch { screen, tris, bins, zbuf } = scratch;
    let to_cam = |v: &[f64; 3]| {
        let p = cam_from_world.apply(&Point3::new(v[0], v[1], v[2]));
        [p.x, p.y, p.z]
    };
    screen.clear();
    screen.resize(vertices.len(), ScreenVertex::default());
    let (wm, hm) = ((w - 1) as f64, (h - 1) as f64);
    vertices.par_chunks(VERTEX_CHUNK).zip(screen.par_chunks_mut(VERTEX_CHUNK)).for_each(
        |(vs, sv)| {
            for (v, s) in vs.iter().zip(sv.iter_mut()) {
                let c = to_cam(v);
                *s = if c[2] >= znear {
                    let uv = project(&c, &k);
                    let cu = if uv[0] < 0.0 {
                        LEFT
                    } else if uv[0] > wm {
                        RIGHT
                    } else {
                        0
                    };
                    let cv = if uv[1] < 0.0 {
                        ABOVE
                    } else if uv[1] > hm {
                        BELOW
                    } else {
                        0
                    };
                    ScreenVertex { p: uv, code: cu | cv }
                } else {
                    ScreenVertex { p: [0.0; 3], code: BEHIND }
                };
            }
        },
    );
    let screen = &*screen;
    tris.resize_with(faces.len().div_ceil(FACE_CHUNK), Vec::new);
    faces.par_chunks(FACE_CHUNK).zip(tris.par_iter_mut()).for_each(|(fs, out)| {
        out.clear();
        for f in fs {
            let [a, b, c] = f.map(|i| screen[i as usize]);
            if a.code & b.code & c.code != 0 {
                continue;
            }
            if (a.code | b.code | c.code) & BEHIND == 0 {
                out.extend(screen_tri([a.p, b.p, c.p], h));
            } else {
                // (Across the near plane, rare: the corners are transformed again, the same
                // operations on the same values as the vertex pass.)
                let corners = f.map(|i| to_cam(&vertices[i as usize]));
                out.extend(clip_project(&corners, znear, &k, h).into_iter().flatten());
            }
        }
    });
    let nbands = h.div_ceil(BAND_ROWS);
    bins.iter_mut().for_each(Vec::clear);
    bins.resize_with(nbands, Vec::new);
    for (c, chunk) in (0u32..).zip(tris.iter()) {
        for (i, t) in (0u32..).zip(chunk) {
            let (b0, b1) = (t.rows.0 / BAND_ROWS, t.rows.1 / BAND_ROWS);
            for bin in bins.iter_mut().take(b1 + 1).skip(b0) {
                bin.push((c, i));
            }
        }
    }
    let min_inv_z = min_inv_z(cam.zfar);
    // The largest accepted 1/z per pixel, 0 = none.
    zbuf.clear();
    zbuf.resize(w * h, 0.0);
    let tris = &*tris;
    zbuf.par_chunks_mut(BAND_ROWS * w).zip(bins.par_iter()).enumerate().for_each(
        |(b, (band, bin))| {
            let r0 = b * BAND_ROWS;
            let r1 = (r0 + band.len() / w).min(h);
            // The span loops vectorise twice as wide with AVX2 (same results, bit for bit).
            geloc_core::simd::dispatch(
                #[inline(always)]
                || {
                    for &(c, i) in bin {
                        if let Some(t) = tris.get(c as usize).and_then(|ch| ch.get(i as usize)) {
                            raster_tri(t, band, r0, r1, w, min_inv_z);
                        }
                    }
                },
            );
        },
    );
    // A select over a vectorised division (AVX2: four pixels per instruction; IEEE division,
    // so the same bits on every path).
    let inv_buf = &*zbuf;
    Ok(geloc_core::simd::dispatch(
        #[inline(always)]
        || inv_buf.iter().map(|&q| if q > 0.0 { (1.0 / q) as f32 } else { 0.0 }).collect(),
    ))
}

/// The smallest `q > 0` with `1 / q` (rounded) `<= zfar`: since the rounded reciprocal is
/// non-increasing, a fragment passes the far plane exactly when its `1/z >= ` this.
fn min_inv_z(zfar: f64) -> f64 {
    let mut t = 1.0 / zfar;
    if !(t > 0.0 && t.is_finite()) {
        return 0.0;
    }
    let up = |x: f64| f64::from_bits(x.to_bits() + 1);
    let down = |x: f64| f64::from_bits(x.to_bits() - 1);
    while 1.0 / t > zfar {
        t = up(t);
    }
    while t > f64::MIN_POSITIVE && 1.0 / down(t) <= zfar {
        t = down(t);
    }
    t
}

/// Clips a camera-frame triangle against `z >= znear` and projects the pieces (at most two).
fn clip_project(c: &[[f64; 3]; 3], znear: f64, k: &Intrinsics, h: usize) -> [Option<ScreenTri>; 2] {
    let mut poly = [[0.0f64; 3]; 4];
    let mut n = 0;
    for i in 0..3 {
        let (a, b) = (c[i], c[(i + 1) % 3]);
        let (ina, inb) = (a[2] >= znear, b[2] >= znear);
        if ina {
            poly[n] = a;
            n += 1;
        }
        if ina != inb {
            let t = (znear - a[2]) / (b[2] - a[2]);
            poly[n] = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), znear];
            n += 1;
        }
    }
    let mut out = [None, None];
    if n < 3 {
        return out;
    }
    let proj = poly.map(|p| project(&p, k));
    for (slot, i) in out.iter_mut().zip(1..n - 1) {
        *slot = screen_tri([proj[0], proj[i], proj[i + 1]], h);
    }
    out
}

/// `(u, v, 1/z)` of a camera-frame point in front of the camera (the one projection both
/// the vertex pass and [`clip_project`] use, so an unclipped triangle gets the same corners
/// either way).
#[inline(always)]
fn project(p: &[f64; 3], k: &Intrinsics) -> [f64; 3] {
    [k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy, 1.0 / p[2]]
}

/// The triangle of projected corners `p` with its row range in an image of `h` rows (`None`:
/// no row of the image).
#[inline(always)]
fn screen_tri(p: [[f64; 3]; 3], h: usize) -> Option<ScreenTri> {
    let vmin = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).ceil().max(0.0);
    let vmax = p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).floor();
    if !(vmin.is_finite() && vmax.is_finite()) || vmax < vmin || vmin > (h - 1) as f64 {
        return None;
    }
    let rows = (vmin as usize, (vmax.min((h - 1) as f64)) as usize);
    Some(ScreenTri { p, rows })
}

/// Edge function: twice the signed area of (a, b, p).
#[inline(always)]
fn edge(a: &[f64; 3], b: &[f64; 3], x: f64, y: f64) -> f64 {
    (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])
}

/// Rows narrower than this are scanned pixel by pixel; wider ones bisect the covered span.
const BISECT_MIN_WIDTH: usize = 12;
/// Coordinates beyond this magnitude take the plain loop (no overflow can break monotonicity).
const MONOTONE_MAX_COORD: f64 = 1e30;

/// Draws one triangle into rows `r0..r1` of a band (`band[(r - r0) * w + u]` holds the largest
/// accepted `1/z`).
#[inline(always)]
fn raster_tri(t: &ScreenTri, band: &mut [f64], r0: usize, r1: usize, w: usize, min_inv_z: f64) {
    let [p0, p1, p2] = &t.p;
    let area = edge(p0, p1, p2[0], p2[1]);
    if area.abs() < 1e-300 || !area.is_finite() {
        return;
    }
    let inv_area = 1.0 / area;
    let umin = p0[0].min(p1[0]).min(p2[0]).ceil().max(0.0);
    let umax = p0[0].max(p1[0]).max(p2[0]).floor().min((w - 1) as f64);
    if umax < umin {
        return;
    }
    let (u0, u1) = (umin as usize, umax as usize);
    let rs = t.rows.0.max(r0);
    let re = (t.rows.1 + 1).min(r1);
    // The three edges as (a, b) of `edge(a, b, ..)`, in barycentric order.
    let edges = [(p1, p2), (p2, p0), (p0, p1)];
    // A finite area leaves only finite x, y; 1/z is finite and positive (z >= znear).
    let small = t.p.iter().all(|q| q.iter().all(|c| c.abs() < MONOTONE_MAX_COORD));
    let bisect = small && u1 - u0 + 1 >= BISECT_MIN_WIDTH;
    let bary = |x: f64, y: f64| edges.map(|(a, b)| edge(a, b, x, y) * inv_area);
    let covered = |b: &[f64; 3]| !(b[0] < -EDGE_EPS || b[1] < -EDGE_EPS || b[2] < -EDGE_EPS);
    let put = |slot: &mut f64, b: [f64; 3]| {
        let inv_z = b[0] * p0[2] + b[1] * p1[2] + b[2] * p2[2];
        if inv_z > 0.0 && inv_z >= min_inv_z && inv_z > *slot {
            *slot = inv_z;
        }
    };
    for r in rs..re {
        let y = r as f64;
        let row = &mut band[(r - r0) * w..(r - r0 + 1) * w];
        if !bisect {
            let mut seen = false;
            for (u, slot) in row.iter_mut().enumerate().take(u1 + 1).skip(u0) {
                let b = bary(u as f64, y);
                if !covered(&b) {
                    if seen && small {
                        break; // past the row's covered interval
                    }
                    continue;
                }
                seen = true;
                put(slot, b);
            }
            continue;
        }
        let Some((lo, hi)) = covered_span(&edges, inv_area, y, u0, u1) else { continue };
        let Some(span) = row.get_mut(lo..=hi) else { continue };
        // Branch-free (vectorisable): every pixel of the span is covered. `x` is the column
        // converted from a u32 (exact; `w` fits: the band is addressable), not an f64 counter,
        // so that the loop carries no floating-point dependency.
        let Ok(lo32) = u32::try_from(lo) else { continue };
        for (du, slot) in (0u32..).zip(span) {
            let b = bary(f64::from(lo32 + du), y);
            let inv_z = b[0] * p0[2] + b[1] * p1[2] + b[2] * p2[2];
            // `slot >= 0`, so `inv_z > slot` implies `inv_z > 0`; NaN is never accepted.
            let cand = if inv_z >= min_inv_z { inv_z } else { 0.0 };
            *slot = slot.max(cand);
        }
    }
}

/// The interval of `u0..=u1` on row `y` where every barycentric coordinate is
/// `>= -EDGE_EPS`, found by bisection on each edge (each coordinate is monotone in `u`).
#[inline(always)]
fn covered_span(
    edges: &[(&[f64; 3], &[f64; 3]); 3],
    inv_area: f64,
    y: f64,
    u0: usize,
    u1: usize,
) -> Option<(usize, usize)> {
    let (mut lo, mut hi) = (u0, u1);
    for &(a, b) in edges {
        // (No NaN here: coordinates below MONOTONE_MAX_COORD cannot overflow.)
        let ok = |u: usize| edge(a, b, u as f64, y) * inv_area >= -EDGE_EPS;
        // d/du of the coordinate has the sign of -(b.y - a.y) * inv_area.
        let slope = b[1] - a[1];
        if slope == 0.0 {
            if !ok(lo) {
                return None;
            }
            continue;
        }
        let falling = (slope > 0.0) == (inv_area > 0.0);
        if falling {
            // Covered on a prefix: the last covered u in lo..=hi.
            if !ok(lo) {
                return None;
            }
            if !ok(hi) {
                // ok(lo) and !ok(hi): the last covered u.
                hi = boundary(lo, hi, |u| !ok(u)) - 1;
            }
        } else {
            // Covered on a suffix: the first covered u in lo..=hi.
            if !ok(hi) {
                return None;
            }
            if !ok(lo) {
                lo = boundary(lo, hi, ok);
            }
        }
    }
    Some((lo, hi))
}

/// The first `u` in `a + 1..=b` where `flipped(u)` holds, given `!flipped(a)` and
/// `flipped(b)` and a predicate that flips once on `a..=b` (bisection).
fn boundary(mut a: usize, mut b: usize, flipped: impl Fn(usize) -> bool) -> usize {
    while b - a > 1 {
        let mid = a + (b - a) / 2;
        if flipped(mid) {
            b = mid;
        } else {
            a = mid;
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform numbers in [0, 1) from a xorshift64 generator seeded with `s`.
    fn xorshift(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The plain per-pixel loop the module docs define (every bbox pixel tested, `z = 1 / (1/z)`
    /// per fragment, min-z buffer), the reference the fast path must equal bit for bit.
    fn reference(t: &ScreenTri, zbuf: &mut [f64], w: usize, h: usize, zfar: f64) {
        let [p0, p1, p2] = &t.p;
        let area = edge(p0, p1, p2[0], p2[1]);
        if area.abs() < 1e-300 || !area.is_finite() {
            return;
        }
        let inv_area = 1.0 / area;
        let umin = p0[0].min(p1[0]).min(p2[0]).ceil().max(0.0);
        let umax = p0[0].max(p1[0]).max(p2[0]).floor().min((w - 1) as f64);
        if umax < umin {
            return;
        }
        for r in t.rows.0..(t.rows.1 + 1).min(h) {
            for u in umin as usize..=umax as usize {
                let (x, y) = (u as f64, r as f64);
                let b0 = edge(p1, p2, x, y) * inv_area;
                let b1 = edge(p2, p0, x, y) * inv_area;
                let b2 = edge(p0, p1, x, y) * inv_area;
                if b0 < -EDGE_EPS || b1 < -EDGE_EPS || b2 < -EDGE_EPS {
                    continue;
                }
                let inv_z = b0 * p0[2] + b1 * p1[2] + b2 * p2[2];
                if inv_z <= 0.0 {
                    continue;
                }
                let z = 1.0 / inv_z;
                let slot = &mut zbuf[r * w + u];
                if z <= zfar && z < *slot {
                    *slot = z;
                }
            }
        }
    }

    #[test]
    fn fast_rasteriser_equals_the_plain_loop_bit_for_bit() {
        let (w, h) = (97usize, 61usize);
        let k = Intrinsics { fx: 70.0, fy: 68.0, cx: 48.3, cy: 30.1 };
        let mut rnd = xorshift(0x9e37_79b9_7f4a_7c15);
        let (znear, zfar) = (0.05, 6.0);
        let mut tris = Vec::new();
        for i in 0..3000 {
            // Small, large, slivers and triangles crossing the near plane or the far plane.
            let size = [0.02, 0.3, 3.0][i % 3];
            let c = [rnd() * 4.0 - 2.0, rnd() * 3.0 - 1.5, rnd() * 7.0 - 0.5];
            let mut v = [[0.0; 3]; 3];
            for q in &mut v {
                *q = [c[0] + (rnd() - 0.5) * size, c[1] + (rnd() - 0.5) * size, c[2]];
                q[2] += (rnd() - 0.5) * size;
            }
            if i % 7 == 0 {
                v[2] = [v[0][0] + 1e-7, v[0][1] + 2.0, v[0][2]]; // a sliver
            }
            tris.extend(clip_project(&v, znear, &k, h).into_iter().flatten());
        }
        assert!(tris.len() > 1500, "{}", tris.len());
        let mut zref = vec![f64::INFINITY; w * h];
        let mut inv = vec![0.0f64; w * h];
        let min_inv = min_inv_z(zfar);
        for t in &tris {
            reference(t, &mut zref, w, h, zfar);
            raster_tri(t, &mut inv, 0, h, w, min_inv);
        }
        let mut covered = 0;
        for (a, b) in zref.iter().zip(&inv) {
            let fast = if *b > 0.0 { 1.0 / b } else { f64::INFINITY };
            assert_eq!(a.to_bits(), fast.to_bits(), "{a} vs {fast}");
            covered += usize::from(a.is_finite());
        }
        assert!(covered > w * h / 2, "{covered}");
        // The far-plane threshold is the exact boundary.
        for zf in [20.0, 6.0, 0.3, 1e-3, 7.123_456_789] {
            let t = min_inv_z(zf);
            assert!(1.0 / t <= zf && 1.0 / f64::from_bits(t.to_bits() - 1) > zf, "{zf}");
        }
        assert_eq!(min_inv_z(f64::INFINITY), 0.0);
    }

    #[test]
    fn culling_and_vertex_projection_equal_clipping_every_face() {
        // Planar patches (8 x 8 grids of shared vertices, like a scan mesh's surfaces) of
        // random position, orientation and size around a posed camera: in view, beside it,
        // behind it, across the near plane or an image border. render_depth (culling,
        // per-vertex projection) must equal clipping and drawing every face with the plain
        // loop, bit for bit, and drawing only the faces it may cull must change the image.
        let (w, h) = (83usize, 57usize);
        let k = Intrinsics { fx: 60.0, fy: 61.0, cx: 41.2, cy: 27.9 };
        let mut rnd = xorshift(0x2545_f491_4f6c_dd1d);
        let r = nalgebra::Rotation3::from_euler_angles(0.1, -0.2, 0.05).into_inner();
        let pose =
            WorldFromCam::from_rt(&r, &nalgebra::Vector3::new(0.3, -0.1, 0.2)).expect("a rotation");
        let (znear, zfar) = (0.05, 8.0);
        let (mut vertices, mut faces) = (Vec::new(), Vec::<[u32; 3]>::new());
        for _ in 0..80 {
            let c = [rnd() * 12.0 - 6.0, rnd() * 8.0 - 4.0, rnd() * 9.0 - 2.0];
            let rot = nalgebra::Rotation3::from_euler_angles(rnd() * 6.3, rnd() * 6.3, rnd() * 6.3);
            let (a, b) = (rot * nalgebra::Vector3::x(), rot * nalgebra::Vector3::y());
            let size = 0.3 + rnd() * 1.7;
            let base = vertices.len() as u32;
            for j in 0..9 {
                for i in 0..9 {
                    let st = [i, j].map(|x| (f64::from(x) / 8.0 - 0.5) * size);
                    vertices.push([0, 1, 2].map(|d| c[d] + st[0] * a[d] + st[1] * b[d]));
                }
            }
            for j in 0..8u32 {
                for i in 0..8u32 {
                    let q = base + 9 * j + i;
                    faces.extend([[q, q + 1, q + 10], [q, q + 10, q + 9]]);
                }
            }
        }
        let cam =
            RasterCamera { intrinsics: k, world_from_cam: pose, width: w, height: h, znear, zfar };
        let got = render_depth(&vertices, &faces, &cam).expect("renders");
        let cam_from_world = pose.inverse();
        let cp: Vec<[f64; 3]> = vertices
            .iter()
            .map(|v| {
                let p = cam_from_world.apply(&Point3::new(v[0], v[1], v[2]));
                [p.x, p.y, p.z]
            })
            .collect();
        // Every face drawn; and only the faces wholly on one side of a border (as the culling
        // rule, but with each border 2 px inside the image).
        let (mut zref, mut zin) = (vec![f64::INFINITY; w * h], vec![f64::INFINITY; w * h]);
        let (mut culled, mut crossing) = (0, 0);
        for f in &faces {
            let c = f.map(|i| cp[i as usize]);
            let uv = |q: &[f64; 3]| [k.fx * q[0] / q[2] + k.cx, k.fy * q[1] / q[2] + k.cy];
            let front = c.iter().filter(|q| q[2] >= znear).count();
            crossing += usize::from(front == 1 || front == 2);
            let beyond = |m: f64| {
                front == 3
                    && (c.iter().all(|q| uv(q)[0] < m)
                        || c.iter().all(|q| uv(q)[0] > (w - 1) as f64 - m)
                        || c.iter().all(|q| uv(q)[1] < m)
                        || c.iter().all(|q| uv(q)[1] > (h - 1) as f64 - m))
            };
            culled += usize::from(front == 0 || beyond(0.0));
            for t in clip_project(&c, znear, &k, h).into_iter().flatten() {
                reference(&t, &mut zref, w, h, zfar);
                if beyond(2.0) {
                    reference(&t, &mut zin, w, h, zfar);
                }
            }
        }
        let n = faces.len();
        assert!(culled > n / 4 && culled < n - n / 10 && crossing > 50, "{culled}, {crossing}");
        let near_border = zin.iter().filter(|z| z.is_finite()).count();
        assert!(near_border > 50, "{near_border}");
        let mut covered = 0;
        for (a, b) in zref.iter().zip(&got) {
            let want = if a.is_finite() { *a as f32 } else { 0.0 };
            assert_eq!(want.to_bits(), b.to_bits(), "{want} vs {b}");
            covered += usize::from(a.is_finite());
        }
        assert!(covered > w * h / 3 && covered < w * h, "{covered}");
        // A scratch reused across views (and sizes) gives the same output as a fresh one.
        let mut scratch = RasterScratch::default();
        let small = RasterCamera { width: 40, height: 30, ..cam };
        for c in [&small, &cam, &small] {
            let fresh = render_depth(&vertices, &faces, c).expect("renders");
            let reused = render_depth_with(&vertices, &faces, c, &mut scratch).expect("renders");
            assert_eq!(reused, fresh);
        }
    }
}
