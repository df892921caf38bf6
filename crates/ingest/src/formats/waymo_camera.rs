//! Waymo camera-side geometry: undistorting a camera image to the pinhole model of its own
//! intrinsics, and z-buffered projection of world points into a pinhole camera.
//!
//! Undistortion: Waymo images are distorted with the OpenCV model `[k1, k2, p1, p2, k3]` of
//! `CameraCalibration.intrinsic`. The undistorted image has the same size and the same
//! `fx, fy, cx, cy` (pixel-centre convention); output pixel `(u, v)` samples the source at
//! `K · distort(K⁻¹ (u, v, 1))` bilinearly (the forward model, so no iteration is needed;
//! fixed point at 1/2048 px through a [`crate::undistort::UndistortMap`] built once per
//! camera, [`undistort_map`]); pixels whose source falls outside the image are black. Projection: a point is kept when
//! its camera-frame z exceeds [`MIN_Z`]; pixel `(round(u), round(v))` of the pinhole
//! projection receives it, and the nearest point wins (a z-buffer, unlike DUSt3R's
//! last-write-wins). Unfilled pixels stay 0 (invalid). Visibility: the lidar's own surface
//! (triangles of neighbouring range-image returns) is rasterised into the camera
//! ([`surface_zbuffer`]) and points clearly behind it are removed ([`remove_hidden`]): the roof
//! lidar sees surfaces the cameras cannot (parallax), which a per-pixel z-buffer misses.
//! The points are projected once per camera ([`project_points`]) for both, by a branch-free
//! loop compiled for AVX2 where the CPU has it (the same values bit for bit as the plain
//! per-point rule, [`project_points_plain`]); surface triangles whose corners all lie beyond
//! one side of the image are culled before set-up.
//! [`surface_zbuffer`] / [`surface_from_projection`] and [`remove_hidden`] are the plain
//! definition (a dense surface, then a 3x3 test per depth pixel); ingest uses
//! [`remove_hidden_points`], which computes the same result (bit for bit, tested) while
//! rasterising the surface only at the pixels the test reads (see [`hidden`]).

use geloc_core::convert::waymo::Distortion;
use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use nalgebra::Point3;

use crate::formats::waymo_lidar::LidarPoints;
use crate::store::Rgb8;
use crate::undistort::{SourceRegion, UndistortMap};

pub mod hidden;
pub use hidden::{remove_hidden_points, HiddenScratch};

/// Nearest camera-frame depth (metres) a lidar point may have to be projected.
pub const MIN_Z: f64 = 0.1;

/// Whether any distortion coefficient is non-zero.
pub fn is_distorted(d: &Distortion) -> bool {
    d.iter().any(|&c| c != 0.0)
}

/// OpenCV's forward distortion of normalised image coordinates.
pub fn distort(d: &Distortion, x: f64, y: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3] = *d;
    let r2 = x * x + y * y;
    let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    (xd, yd)
}

/// The resampling map of [`undistort`] for a `w x h` camera (build it once per camera and
/// use [`undistort_with`]): output pixel `(u, v)` samples `K · distort(K⁻¹ (u, v, 1))`, inside
/// `[0, W-1) x [0, H-1)` only (both bilinear taps in the image), bilinearly in the fixed point
/// of [`crate::undistort`] (1/2048 px).
pub fn undistort_map(k: &Intrinsics, d: &Distortion, w: usize, h: usize) -> UndistortMap {
    // (Per pixel, not `from_normalized_rows` with a vectorised row loop: that ran 4 % fewer
    // instructions on a Waymo ingest but took 1-5 % more CPU time, 5 of 5 alternating runs.)
    UndistortMap::from_normalized(k, w, h, SourceRegion::HalfOpen, |a, b| {
        let (xd, yd) = distort(d, a, b);
        (k.fx * xd + k.cx, k.fy * yd + k.cy)
    })
}

/// `img` resampled by `map` (from [`undistort_map`] of the image's size; `None` otherwise).
pub fn undistort_with(img: &Rgb8, map: &UndistortMap) -> Option<Rgb8> {
    if (map.width, map.height) != (img.width as usize, img.height as usize) {
        return None;
    }
    let data = map.remap_u8(&img.data, 3).ok()?;
    Some(Rgb8 { width: img.width, height: img.height, data })
}

/// The pinhole (undistorted) image of `img` for intrinsics `k` and distortion `d` (black
/// where the source falls outside the image).
pub fn undistort(img: &Rgb8, k: &Intrinsics, d: &Distortion) -> Rgb8 {
    let map = undistort_map(k, d, img.width as usize, img.height as usize);
    undistort_with(img, &map).unwrap_or_else(|| Rgb8 {
        width: img.width,
        height: img.height,
        data: vec![0; img.data.len()],
    })
}

/// Lidar points projected into one pinhole camera, once per camera (shared by
/// [`depth_from_projection`] and the surface of [`surface_from_projection`] /
/// [`remove_hidden_points`]). [`project_points_into`] refills one without reallocating.
#[derive(Debug, Clone, Default)]
pub struct CameraProjection {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Per point: `(fx x / z + cx, fy y / z + cy, 1 / z)` in the camera frame (`1 / z` for the
    /// surface's interpolation); `[0, 0, 0]` where `code` is [`OUT_BEHIND`].
    pub uvi: Vec<[f64; 3]>,
    /// Per point: [`OUT_LEFT`] | [`OUT_RIGHT`] | [`OUT_TOP`] | [`OUT_BOTTOM`] (the pixel-centre
    /// rectangle `[0, W-1] x [0, H-1]`), or [`OUT_BEHIND`] when `z <= MIN_Z` (or NaN).
    pub code: Vec<u8>,
    /// The points in front whose pixel `(round(u), round(v))` (`floor(u + 0.5)`, likewise
    /// `v`) lies in the image, in point order: `(row-major pixel index, z as f32)`.
    pub hits: Vec<(usize, f32)>,
    /// Per point, during [`project_points_into`]: its pixel index or [`NO_HIT`], and `z`.
    pixel: Vec<u32>,
    z: Vec<f32>,
}

/// The pixel index of a point without a hit, during [`project_points_into`].
const NO_HIT: u32 = u32::MAX;

/// Outcode: `u < 0`.
pub const OUT_LEFT: u8 = 1;
/// Outcode: `u > W - 1`.
pub const OUT_RIGHT: u8 = 2;
/// Outcode: `v < 0`.
pub const OUT_TOP: u8 = 4;
/// Outcode: `v > H - 1`.
pub const OUT_BOTTOM: u8 = 8;
/// Outcode: not in front of the camera (`z <= MIN_Z`), or no point.
pub const OUT_BEHIND: u8 = 16;

/// Projects `points` (world frame) into a pinhole camera of size `w x h`.
pub fn project_points(
    points: &[Point3<f64>],
    world_from_cam: &WorldFromCam,
    k: &Intrinsics,
    w: usize,
    h: usize,
) -> CameraProjection {
    let mut proj = CameraProjection::default();
    project_points_into(&mut proj, points, world_from_cam, k, w, h);
    proj
}

/// [`project_points`] into an existing projection, reusing its buffers.
///
/// Images of fewer than `2^32 - 1` pixels take a branch-free loop over the points (compiled
/// for AVX2 through [`geloc_core::simd::dispatch`]; every value is computed, and those of
/// points behind the camera are replaced after), then an in-order pass that collects the
/// hits. The camera-frame point is `cam_from_world.apply(p)` written out (nalgebra's
/// unit-quaternion rotation `t = 2 v × p`, `p + w t + v × t`, in its order of operations, then
/// the translation), so every value equals [`project_points_plain`]'s bit for bit (tested);
/// larger images use that plain loop.
pub fn project_points_into(
    proj: &mut CameraProjection,
    points: &[Point3<f64>],
    world_from_cam: &WorldFromCam,
    k: &Intrinsics,
    w: usize,
    h: usize,
) {
    if w.checked_mul(h).is_none_or(|n| n >= NO_HIT as usize) {
        project_points_plain(proj, points, world_from_cam, k, w, h);
        return;
    }
    let cam_from_world = world_from_cam.inverse();
    let iso = cam_from_world.isometry();
    let qc = iso.rotation.quaternion().coords;
    let (vx, vy, vz, qw) = (qc[0], qc[1], qc[2], qc[3]);
    let tr = iso.translation.vector;
    let (trx, try_, trz) = (tr[0], tr[1], tr[2]);
    let (wm, hm) = (w as f64 - 1.0, h as f64 - 1.0);
    let (wf, hf) = (w as f64, h as f64);
    proj.width = w;
    proj.height = h;
    let n = points.len();
    proj.uvi.resize(n, [0.0; 3]);
    proj.code.resize(n, OUT_BEHIND);
    proj.pixel.resize(n, NO_HIT);
    proj.z.resize(n, 0.0);
    let (fx, fy, cx, cy) = (k.fx, k.fy, k.cx, k.cy);
    let CameraProjection { uvi, code, pixel, z, hits, .. } = proj;
    geloc_core::simd::dispatch(
        #[inline(always)]
        || {
            let (uvi, code) = (&mut uvi[..n], &mut code[..n]);
            let (pixel, z) = (&mut pixel[..n], &mut z[..n]);
            for i in 0..n {
                let (px, py, pz) = (points[i].x, points[i].y, points[i].z);
                // `UnitQuaternion * Vector3` of nalgebra, then `+ translation`.
                let (tx, ty, tz) = (
                    (vy * pz - vz * py) * 2.0,
                    (vz * px - vx * pz) * 2.0,
                    (vx * py - vy * px) * 2.0,
                );
                let (sx, sy, sz) = (vy * tz - vz * ty, vz * tx - vx * tz, vx * ty - vy * tx);
                let qx = tx * qw + sx + px + trx;
                let qy = ty * qw + sy + py + try_;
                let qz = tz * qw + sz + pz + trz;
                let front = qz > MIN_Z;
                let (u, v) = (fx * qx / qz + cx, fy * qy / qz + cy);
                let iz = 1.0 / qz;
                uvi[i] = if front { [u, v, iz] } else { [0.0; 3] };
                let out = (if u < 0.0 { OUT_LEFT } else { 0 })
                    | (if u > wm { OUT_RIGHT } else { 0 })
                    | (if v < 0.0 { OUT_TOP } else { 0 })
                    | (if v > hm { OUT_BOTTOM } else { 0 });
                code[i] = if front { out } else { OUT_BEHIND };
                // As in the plain loop: `floor(a)` is in `[0, W)` exactly when `a` is (NaN
                // fails), and there it is `a` truncated. The pixel index is computed in
                // floats without a conversion instruction (which does not vectorise well):
                // `floor` of a value in `[0, 2^52)` by [`floor_nonneg`], then `b W + a`
                // (exact: an integer below `2^32`), whose low 32 bits after adding `2^52` are
                // the integer. Elsewhere the value is not used.
                let (a, b) = (u + 0.5, v + 0.5);
                let inside = front & (a >= 0.0) & (a < wf) & (b >= 0.0) & (b < hf);
                let at_f = floor_nonneg(b) * wf + floor_nonneg(a);
                let at = (at_f + TWO_52).to_bits() as u32;
                pixel[i] = if inside { at } else { NO_HIT };
                z[i] = qz as f32;
            }
        },
    );
    hits.clear();
    for (&p, &zf) in pixel.iter().zip(z.iter()) {
        if p != NO_HIT {
            hits.push((p as usize, zf));
        }
    }
}

/// `2^52`: a float in `[2^52, 2^53)` has integer spacing.
const TWO_52: f64 = 4_503_599_627_370_496.0;

/// `x.floor()` for `0 <= x < 2^52` (any value elsewhere, NaN included), in float
/// arithmetic only: `(x + 2^52) - 2^52` is `x` rounded to the nearest integer, moved down by
/// one where that is above `x`.
#[inline(always)]
fn floor_nonneg(x: f64) -> f64 {
    let r = (x + TWO_52) - TWO_52;
    if r > x {
        r - 1.0
    } else {
        r
    }
}

/// [`project_points_into`] one point at a time (the plain rule; used for images of `2^32 - 1`
/// pixels or more, and as the reference of the tests).
pub fn project_points_plain(
    proj: &mut CameraProjection,
    points: &[Point3<f64>],
    world_from_cam: &WorldFromCam,
    k: &Intrinsics,
    w: usize,
    h: usize,
) {
    let cam_from_world = world_from_cam.inverse();
    let (wm, hm) = (w as f64 - 1.0, h as f64 - 1.0);
    let (wf, hf) = (w as f64, h as f64);
    proj.width = w;
    proj.height = h;
    proj.hits.clear();
    // Every slot is written below; resizing only sets the length (no per-point capacity check).
    proj.uvi.resize(points.len(), [0.0; 3]);
    proj.code.resize(points.len(), OUT_BEHIND);
    for ((p, uvi), code) in points.iter().zip(&mut proj.uvi).zip(&mut proj.code) {
        let q = cam_from_world.apply(p);
        if q.z > MIN_Z {
            let (u, v) = (k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy);
            *uvi = [u, v, 1.0 / q.z];
            *code = (if u < 0.0 { OUT_LEFT } else { 0 })
                | (if u > wm { OUT_RIGHT } else { 0 })
                | (if v < 0.0 { OUT_TOP } else { 0 })
                | (if v > hm { OUT_BOTTOM } else { 0 });
            // The outcodes are of the pixel-centre rectangle; a point up to half a pixel
            // outside it still rounds into the image. `floor(a)` is in `[0, W)` exactly when
            // `a` is (NaN fails), and there it is `a` truncated.
            let (a, b) = (u + 0.5, v + 0.5);
            if a >= 0.0 && a < wf && b >= 0.0 && b < hf {
                proj.hits.push((b as usize * w + a as usize, q.z as f32));
            }
        } else {
            *uvi = [0.0; 3];
            *code = OUT_BEHIND;
        }
    }
}

/// Sparse z-depth of `points` (world frame) seen by a pinhole camera of size `w x h`;
/// returns the map and the number of filled pixels.
pub fn project_depth(
    points: &[Point3<f64>],
    world_from_cam: &WorldFromCam,
    k: &Intrinsics,
    w: usize,
    h: usize,
) -> (DepthMap, usize) {
    depth_from_projection(&project_points(points, world_from_cam, k, w, h))
}

/// [`project_depth`] of an existing projection: pixel `(round(u), round(v))` of each point in
/// front receives its z, the nearest wins.
pub fn depth_from_projection(proj: &CameraProjection) -> (DepthMap, usize) {
    let mut depth = DepthMap::zeros(proj.width, proj.height);
    let data = depth.data_mut();
    let mut filled = 0;
    for &(i, z) in &proj.hits {
        let Some(cell) = data.get_mut(i) else { continue };
        // `z > MIN_Z`, so a filled cell is never 0.
        if *cell == 0.0 {
            filled += 1;
            *cell = z;
        } else if z < *cell {
            *cell = z;
        }
    }
    (depth, filled)
}

/// Three neighbouring range-image returns whose ranges differ by at most this factor are taken
/// as one surface patch (larger spreads are depth discontinuities and occlude nothing).
pub const SURFACE_RANGE_RATIO: f32 = 1.1;
/// A projected point farther than `surface * (1 + VISIBILITY_SLACK) + VISIBILITY_SLACK_M` is
/// hidden behind the lidar surface.
pub const VISIBILITY_SLACK: f64 = 0.02;
/// Absolute part of the visibility slack, metres.
pub const VISIBILITY_SLACK_M: f64 = 0.05;

/// The nearest z of the lidar's own surface (range-image triangles of neighbouring returns,
/// columns wrapping around in azimuth) at each pixel centre of a pinhole camera;
/// `f32::INFINITY` where no patch covers the pixel. Triangles with a vertex behind [`MIN_Z`]
/// or a bounding box over an eighth of the image are skipped.
pub fn surface_zbuffer(
    lidar: &LidarPoints,
    world_from_cam: &WorldFromCam,
    k: &Intrinsics,
    w: usize,
    h: usize,
) -> Vec<f32> {
    surface_from_projection(lidar, &project_points(&lidar.points, world_from_cam, k, w, h))
}

/// [`surface_zbuffer`] of an existing projection of `lidar.points`. Triangles whose three
/// vertices lie beyond the same side of the image rectangle are skipped before set-up (they
/// cover no pixel centre), which leaves the result unchanged.
pub fn surface_from_projection(lidar: &LidarPoints, proj: &CameraProjection) -> Vec<f32> {
    let (w, h) = (proj.width, proj.height);
    // The largest 1/z per pixel (0 = none): `(1 / q) as f32` is non-increasing in `q`, so the
    // nearest z is the reciprocal of the largest 1/z and no fragment divides.
    let mut inv_buf = vec![0.0f64; w * h];
    let max_extent = (w.max(h) as f64 / 8.0).max(4.0);
    for g in &lidar.grids {
        // Per cell: the outcode of its point, OUT_BEHIND without one.
        let codes: Vec<u8> = g
            .cells
            .iter()
            .map(|c| c.and_then(|(i, _)| proj.code.get(i as usize).copied()).unwrap_or(OUT_BEHIND))
            .collect();
        let code = |i: usize, j: usize| codes.get(i * g.width + j).copied().unwrap_or(OUT_BEHIND);
        for i in 0..g.height.saturating_sub(1) {
            for j in 0..g.width {
                let jn = (j + 1) % g.width;
                let cq = [code(i, j), code(i, jn), code(i + 1, j), code(i + 1, jn)];
                // No triangle of the quad can be drawn when every corner is out on one side
                // (or behind, which rejects any triangle using that corner).
                if cq[0] & cq[1] & cq[2] & cq[3] != 0 {
                    continue;
                }
                let quad = [g.get(i, j), g.get(i, jn), g.get(i + 1, j), g.get(i + 1, jn)];
                quad_triangles(cq, quad, proj, |_, t| raster(&mut inv_buf, w, h, t, max_extent));
            }
        }
    }
    inv_buf.into_iter().map(|q| if q > 0.0 { (1.0 / q) as f32 } else { f32::INFINITY }).collect()
}

/// The surface triangles of one range-image quad (corners `(i, j)`, `(i, j+1)`, `(i+1, j)`,
/// `(i+1, j+1)`: their outcodes `cq` and cells `quad`) as screen-space `(u, v, 1/z)`: the
/// triangles `[0, 1, 2]` and `[1, 3, 2]` whose three corners have a point in front of the
/// camera, are not all out beyond one side of the image, and whose ranges differ by at most
/// [`SURFACE_RANGE_RATIO`]; `f` gets each triangle's three point indices and corners. Shared
/// by the reference z-buffer and [`hidden`]'s fast path (inlined into both).
#[inline(always)]
pub(crate) fn quad_triangles(
    cq: [u8; 4],
    quad: [Option<(u32, f32)>; 4],
    proj: &CameraProjection,
    mut f: impl FnMut([u32; 3], [[f64; 3]; 3]),
) {
    for tri in [[0, 1, 2], [1, 3, 2]] {
        let tc = [cq[tri[0]], cq[tri[1]], cq[tri[2]]];
        if (tc[0] | tc[1] | tc[2]) & OUT_BEHIND != 0 || tc[0] & tc[1] & tc[2] != 0 {
            continue;
        }
        let (Some(a), Some(b), Some(c)) = (quad[tri[0]], quad[tri[1]], quad[tri[2]]) else {
            continue;
        };
        let (lo, hi) = (a.1.min(b.1).min(c.1), a.1.max(b.1).max(c.1));
        if hi > lo * SURFACE_RANGE_RATIO {
            continue;
        }
        // (u, v, 1/z) of a corner.
        let get = |v: (u32, f32)| proj.uvi.get(v.0 as usize).copied();
        if let (Some(pa), Some(pb), Some(pc)) = (get(a), get(b), get(c)) {
            f([a.0, b.0, c.0], [pa, pb, pc]);
        }
    }
}

/// Rasterises one screen-space triangle `(u, v, 1/z)` into a buffer of the largest `1/z` per
/// pixel (1/z interpolated linearly, with the reciprocal of the area taken once per triangle). A pixel is covered when all three barycentric coordinates `edge / area` are
/// `>= 0`, tested by the signs of the edge functions and the area (branch-free).
fn raster(inv_buf: &mut [f64], w: usize, h: usize, t: [[f64; 3]; 3], max_extent: f64) {
    let umin = t[0][0].min(t[1][0]).min(t[2][0]);
    let umax = t[0][0].max(t[1][0]).max(t[2][0]);
    let vmin = t[0][1].min(t[1][1]).min(t[2][1]);
    let vmax = t[0][1].max(t[1][1]).max(t[2][1]);
    if umax - umin > max_extent || vmax - vmin > max_extent {
        return;
    }
    let (x0, x1) = (ceil(umin).max(0.0), floor(umax).min(w as f64 - 1.0));
    let (y0, y1) = (ceil(vmin).max(0.0), floor(vmax).min(h as f64 - 1.0));
    if x0 > x1 || y0 > y1 {
        return;
    }
    let area =
        (t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]);
    if area.abs() < 1e-12 {
        return;
    }
    // `e * sign >= 0` for the three edges: `e / area` is not negative.
    let sign = if area > 0.0 { 1.0 } else { -1.0 };
    let inv_area = 1.0 / area;
    let iz = [t[0][2], t[1][2], t[2][2]];
    let (xa, xb) = (x0 as usize, x1 as usize);
    for y in y0 as usize..=y1 as usize {
        let py = y as f64;
        let Some(row) = inv_buf.get_mut(y * w + xa..=y * w + xb) else { return };
        let mut px = x0;
        for slot in row {
            let edge = |a: [f64; 3], b: [f64; 3]| {
                (b[0] - a[0]) * (py - a[1]) - (px - a[0]) * (b[1] - a[1])
            };
            let e = [edge(t[1], t[2]), edge(t[2], t[0]), edge(t[0], t[1])];
            let covered = (e[0] * sign >= 0.0) & (e[1] * sign >= 0.0) & (e[2] * sign >= 0.0);
            let inv = (e[0] * iz[0] + e[1] * iz[1] + e[2] * iz[2]) * inv_area;
            // NaN and uncovered pixels leave the slot as it is.
            *slot = slot.max(if covered { inv } else { 0.0 });
            px += 1.0;
        }
    }
}

/// `x.ceil()` without the libm call (baseline x86-64 has no rounding instruction): exact for
/// `|x| < 2^63`; beyond (and for NaN) it differs only where the bounding box above rejects the
/// triangle either way. Branch-free (a fractional part is as likely below as above a half, so
/// a branch would be mispredicted often): `t + 1` is selected by masking the bits of `1.0`,
/// and `t + 0.0` is `t` (`t`, converted from an integer, is never `-0.0`).
#[inline(always)]
fn ceil(x: f64) -> f64 {
    let t = x as i64 as f64;
    t + f64::from_bits(1.0f64.to_bits() & 0u64.wrapping_sub(u64::from(t < x)))
}

/// `x.floor()` as [`ceil`].
#[inline(always)]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    t - f64::from_bits(1.0f64.to_bits() & 0u64.wrapping_sub(u64::from(t > x)))
}

/// Zeroes the depths that lie behind the lidar surface (`surface` from [`surface_zbuffer`]:
/// points the roof lidar saw but the camera cannot, the lidar–camera parallax); returns how
/// many were removed. A point is hidden only when it is behind the surface at every pixel
/// centre of its 3x3 neighbourhood (the point may sit anywhere within its pixel, and an
/// uncovered neighbour means it may be seen past an occluder's edge).
pub fn remove_hidden(depth: &mut DepthMap, surface: &[f32]) -> usize {
    let (w, h) = (depth.width(), depth.height());
    if surface.len() != w * h {
        return 0;
    }
    let mut removed = 0;
    let data = depth.data_mut();
    for y in 0..h {
        for x in 0..w {
            let d = f64::from(data[y * w + x]);
            if d <= 0.0 {
                continue;
            }
            let mut far = 0.0f32;
            for yy in y.saturating_sub(1)..(y + 2).min(h) {
                for xx in x.saturating_sub(1)..(x + 2).min(w) {
                    far = far.max(surface[yy * w + xx]);
                }
            }
            if far.is_finite() && d > f64::from(far) * (1.0 + VISIBILITY_SLACK) + VISIBILITY_SLACK_M
            {
                data[y * w + x] = 0.0;
                removed += 1;
            }
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zbuffer_keeps_nearest_and_rounds_to_pixel_centres() {
        let k = Intrinsics::new(10.0, 10.0, 1.5, 1.5).unwrap();
        let pose = WorldFromCam::identity();
        // Two points on the ray of pixel (2, 1), a farther one first; one at u = 0.49 -> 0.
        let pts = [
            Point3::new(0.5 * 4.0 / 10.0, -0.5 * 4.0 / 10.0, 4.0),
            Point3::new(0.5 * 2.0 / 10.0, -0.5 * 2.0 / 10.0, 2.0),
            Point3::new(-1.01 * 3.0 / 10.0, 0.0, 3.0),
            Point3::new(0.0, 0.0, -5.0),
        ];
        let (d, n) = project_depth(&pts, &pose, &k, 4, 4);
        assert_eq!(n, 2);
        assert_eq!(d.get(2, 1), Some(2.0));
        assert_eq!(d.get(0, 2), Some(3.0));
        assert_eq!(d.get(0, 1), None);
    }

    #[test]
    fn projection_equals_the_plain_per_point_rule() {
        use nalgebra::{Matrix3, Vector3};
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -1.1, 2.0);
        let m: Matrix3<f64> = *r.matrix();
        let pose = WorldFromCam::from_rt(&m, &Vector3::new(5.0, -3.0, 1.5)).unwrap();
        let k = Intrinsics::new(50.0, 52.0, 31.5, 23.5).unwrap();
        let (w, h) = (64, 48);
        // Camera-frame points: around the near plane (both sides, within rounding of it),
        // in and out of the image, far, behind; then NaN and huge world points.
        let mut cam = Vec::new();
        let mut seed = 1u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in 0..4000 {
            let z = match n % 4 {
                0 => MIN_Z + (next() - 0.5) * 1e-15,
                1 => MIN_Z + (next() - 0.5) * 1e-6,
                2 => (next() - 0.5) * 200.0,
                _ => next() * 1e4,
            };
            cam.push(Point3::new((next() - 0.5) * 3.0 * z.abs(), (next() - 0.5) * 2.0 * z, z));
        }
        let mut pts: Vec<Point3<f64>> = cam.iter().map(|p| pose.apply(p)).collect();
        pts.push(Point3::new(f64::NAN, 0.0, 1.0));
        pts.push(Point3::new(1e300, -1e300, 1e300));
        pts.push(Point3::new(f64::INFINITY, 0.0, 0.0));
        let proj = project_points(&pts, &pose, &k, w, h);
        let inv = pose.inverse();
        let mut hits = Vec::new();
        let mut behind = 0;
        for (i, p) in pts.iter().enumerate() {
            let q = inv.apply(p);
            if q.z > MIN_Z {
                let (u, v) = (k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy);
                let want = [u, v, 1.0 / q.z].map(f64::to_bits);
                assert_eq!(proj.uvi[i].map(f64::to_bits), want, "point {i}");
                let (a, b) = ((u + 0.5).floor(), (v + 0.5).floor());
                if a >= 0.0 && b >= 0.0 && a < w as f64 && b < h as f64 {
                    hits.push((b as usize * w + a as usize, q.z as f32));
                }
                assert_eq!(proj.code[i] & OUT_BEHIND, 0);
            } else {
                assert_eq!(proj.code[i], OUT_BEHIND, "point {i}");
                behind += 1;
            }
        }
        assert_eq!(proj.hits, hits);
        assert!(behind > 1000 && hits.len() > 100, "{behind} {}", hits.len());
        // The plain per-point loop (the path of huge images) gives the same projection.
        let mut plain = CameraProjection::default();
        project_points_plain(&mut plain, &pts, &pose, &k, w, h);
        let bits =
            |p: &CameraProjection| p.uvi.iter().map(|c| c.map(f64::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits(&plain), bits(&proj));
        assert_eq!((plain.code, plain.hits), (proj.code.clone(), proj.hits.clone()));
        // Refilling a used projection with fewer points gives the same as a fresh one.
        let mut reused = proj.clone();
        project_points_into(&mut reused, &pts[..100], &pose, &k, w, h);
        let fresh = project_points(&pts[..100], &pose, &k, w, h);
        assert_eq!(bits(&reused), bits(&fresh));
        assert_eq!((reused.code, reused.hits), (fresh.code, fresh.hits));
    }

    #[test]
    fn points_behind_the_lidar_surface_are_removed() {
        use crate::formats::waymo_lidar::RangeGrid;
        // A 3x3-return wall at z = 5 covering the image centre, one return far behind it.
        let k = Intrinsics::new(10.0, 10.0, 5.0, 5.0).unwrap();
        let mut points = Vec::new();
        let mut cells = Vec::new();
        for r in 0..3 {
            for c in 0..3 {
                cells.push(Some((points.len() as u32, 5.0f32)));
                points.push(Point3::new(-2.0 + 2.0 * c as f64, -2.0 + 2.0 * r as f64, 5.0));
            }
        }
        let grid = RangeGrid { height: 3, width: 3, cells };
        let lidar = LidarPoints { points, lasers_used: 1, with_pixel_pose: 0, grids: vec![grid] };
        let pose = WorldFromCam::identity();
        let surf = surface_zbuffer(&lidar, &pose, &k, 11, 11);
        assert!((surf[5 * 11 + 5] - 5.0).abs() < 1e-5, "{}", surf[5 * 11 + 5]);
        assert!(surf[0].is_infinite());
        let behind = [Point3::new(0.2, 0.0, 10.0), Point3::new(-0.4, 0.0, 5.04)];
        let (mut d, n) = project_depth(&behind, &pose, &k, 11, 11);
        assert_eq!(n, 2);
        assert_eq!(remove_hidden(&mut d, &surf), 1);
        assert_eq!(d.get(5, 5), None);
        assert_eq!(d.get(4, 5), Some(5.04));
    }

    #[test]
    fn branch_free_ceil_and_floor_equal_std() {
        let mut vals = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 1e-300, -1e-300, 4503599627370495.5];
        let mut seed = 3u64;
        for n in 0..20000 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let f = (seed >> 11) as f64 / (1u64 << 53) as f64;
            let x = match n % 4 {
                0 => (f - 0.5) * 4000.0,
                1 => ((f - 0.5) * 4000.0).round(),
                2 => ((f - 0.5) * 4000.0).round() + 0.5,
                _ => (f - 0.5) * 2f64.powi(n % 62),
            };
            vals.push(x);
        }
        for x in vals {
            // Equal values (a zero's sign aside: the box clamps with `max(0.0)` either way).
            assert_eq!(ceil(x), x.ceil(), "ceil {x}");
            assert_eq!(floor(x), x.floor(), "floor {x}");
        }
    }

    #[test]
    fn zero_distortion_is_identity() {
        let img = Rgb8 { width: 5, height: 4, data: (0..60).map(|v| v as u8 * 4).collect() };
        let k = Intrinsics::new(4.0, 4.0, 2.0, 1.5).unwrap();
        let out = undistort(&img, &k, &[0.0; 5]);
        // Interior pixels (the last row/column have no right/bottom neighbour) are unchanged.
        for v in 0..3 {
            for u in 0..4 {
                let i = 3 * (v * 5 + u);
                assert_eq!(out.data[i..i + 3], img.data[i..i + 3]);
            }
        }
        assert!(!is_distorted(&[0.0; 5]) && is_distorted(&[0.0, 0.0, 1e-9, 0.0, 0.0]));
    }
}
