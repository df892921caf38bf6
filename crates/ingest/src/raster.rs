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
//! Parallelism: triangles are clipped and projected in parallel (rayon, collected in face
//! order), binned into bands of [`BAND_ROWS`] rows in face order, and bands are rasterised in
//! parallel, each band visiting its triangles in face order. Every pixel is therefore a pure
//! function of the input: the output does not depend on the thread count.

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
    let (w, h) = (cam.width, cam.height);
    if !(cam.znear > 0.0 && cam.zfar > cam.znear) || w == 0 || h == 0 {
        return Err(RasterError::BadCamera(format!(
            "{w}x{h}, znear {}, zfar {}",
            cam.znear, cam.zfar
        )));
    }
    let k = cam.intrinsics;
    let cam_from_world = cam.world_from_cam.inverse();
    let cam_pts: Vec<[f64; 3]> = vertices
        .par_iter()
        .map(|v| {
            let p = cam_from_world.apply(&Point3::new(v[0], v[1], v[2]));
            [p.x, p.y, p.z]
        })
        .collect();
    if let Some((face, index)) = faces
        .iter()
        .enumerate()
        .find_map(|(i, f)| f.iter().find(|&&ix| ix as usize >= vertices.len()).map(|&ix| (i, ix)))
    {
        return Err(RasterError::IndexOutOfRange { face, index, vertices: vertices.len() });
    }
    let tris: Vec<ScreenTri> = faces
        .par_iter()
        .flat_map_iter(|f| {
            let corners = f.map(|i| cam_pts[i as usize]);
            clip_project(&corners, cam.znear, &k, h)
        })
        .collect();
    let nbands = h.div_ceil(BAND_ROWS);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); nbands];
    for (i, t) in tris.iter().enumerate() {
        for bin in bins.iter_mut().take(t.rows.1 / BAND_ROWS + 1).skip(t.rows.0 / BAND_ROWS) {
            bin.push(i as u32);
        }
    }
    let mut zbuf = vec![f64::INFINITY; w * h];
    zbuf.par_chunks_mut(BAND_ROWS * w).zip(bins.par_iter()).enumerate().for_each(
        |(b, (band, bin))| {
            let r0 = b * BAND_ROWS;
            let r1 = (r0 + band.len() / w).min(h);
            for &ti in bin {
                raster_tri(&tris[ti as usize], band, r0, r1, w, cam.zfar);
            }
        },
    );
    Ok(zbuf.into_iter().map(|z| if z.is_finite() { z as f32 } else { 0.0 }).collect())
}

/// Clips a camera-frame triangle against `z >= znear` and projects the pieces.
fn clip_project(c: &[[f64; 3]; 3], znear: f64, k: &Intrinsics, h: usize) -> Vec<ScreenTri> {
    let mut poly: Vec<[f64; 3]> = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (c[i], c[(i + 1) % 3]);
        let (ina, inb) = (a[2] >= znear, b[2] >= znear);
        if ina {
            poly.push(a);
        }
        if ina != inb {
            let t = (znear - a[2]) / (b[2] - a[2]);
            poly.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), znear]);
        }
    }
    if poly.len() < 3 {
        return Vec::new();
    }
    let proj: Vec<[f64; 3]> = poly
        .iter()
        .map(|p| [k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy, 1.0 / p[2]])
        .collect();
    (1..proj.len() - 1)
        .filter_map(|i| {
            let p = [proj[0], proj[i], proj[i + 1]];
            let vmin = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).ceil().max(0.0);
            let vmax = p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).floor();
            if !(vmin.is_finite() && vmax.is_finite()) || vmax < vmin || vmin > (h - 1) as f64 {
                return None;
            }
            let rows = (vmin as usize, (vmax.min((h - 1) as f64)) as usize);
            Some(ScreenTri { p, rows })
        })
        .collect()
}

/// Edge function: twice the signed area of (a, b, p).
fn edge(a: &[f64; 3], b: &[f64; 3], x: f64, y: f64) -> f64 {
    (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])
}

/// Draws one triangle into rows `r0..r1` of a band (`band[(r - r0) * w + u]`).
fn raster_tri(t: &ScreenTri, band: &mut [f64], r0: usize, r1: usize, w: usize, zfar: f64) {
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
    for r in rs..re {
        let y = r as f64;
        let row = &mut band[(r - r0) * w..(r - r0 + 1) * w];
        for (u, z_slot) in row.iter_mut().enumerate().take(u1 + 1).skip(u0) {
            let x = u as f64;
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
            if z <= zfar && z < *z_slot {
                *z_slot = z;
            }
        }
    }
}
