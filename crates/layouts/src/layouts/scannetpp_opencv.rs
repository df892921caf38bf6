//! The ScanNet++ iPhone `OPENCV` lens of the writer's distorted scenes ([`iphone_distorted`]):
//! the forward model, its inverse for rendering, and the ground truth the adapter must
//! deliver (written here from OpenCV's documentation and DUSt3R's `preprocess_scannetpp.py`,
//! independent of the ingest adapter).
//!
//! * Model (OpenCV `k1, k2, p1, p2`): ideal normalised `(x, y)`, `r2 = x^2 + y^2`,
//!   `x' = x (1 + k1 r2 + k2 r2^2) + 2 p1 x y + p2 (r2 + 2 x^2)`,
//!   `y' = y (1 + k1 r2 + k2 r2^2) + p1 (r2 + 2 y^2) + 2 p2 x y`, pixel `fx x' + cx` with the
//!   pixel-centre principal point (COLMAP stores `cx + 0.5`).
//! * Rendering: each distorted pixel centre is inverted by fixed-point iteration (to 1e-12)
//!   and the exact ray cast in the synthetic scene.
//! * Ground-truth K: `cv2.getOptimalNewCameraMatrix(K, D, (W, H), 1, (W, H), True)` as OpenCV
//!   4.x computes it: the 28 non-corner border points of a 9 x 9 grid over the pixel centres
//!   `[0, W-1] x [0, H-1]` are undistorted by `cv::undistortPoints` (5 fixed-point
//!   iterations, OpenCV's default criteria), their bounding box gives the largest scale `s`
//!   that keeps all of them inside the image around the centre `((W-1)/2, (H-1)/2)`;
//!   `K' = (s fx, s fy, (W-1)/2, (H-1)/2)`.
//! * Ground-truth depth: output pixel `(u, v)` of `K'` is distorted to a source position;
//!   outside `[0, W-1] x [0, H-1]` it is 0, else the stored depth (and mask) of the nearest
//!   source pixel `(round(sx), round(sy))` (`cv2.remap(INTER_NEAREST)`).

use geloc_synth::primitives::Ray;
use geloc_synth::Scene;
use nalgebra::{Point3, Vector3};

/// The distortion `[k1, k2, p1, p2]` of distorted iPhone scenes (barrel, with a tangential
/// part), of the size of a phone lens's.
pub const IPHONE_DISTORTION: [f64; 4] = [-0.09, 0.04, 0.0012, -0.0009];

/// Whether scene `k`'s iPhone camera carries [`IPHONE_DISTORTION`] (odd scenes); even scenes
/// have an `OPENCV` camera with zero distortion.
pub fn iphone_distorted(k: usize) -> bool {
    k % 2 == 1
}

/// Distorted normalised coordinates of ideal `(x, y)`.
pub fn distort(d: &[f64; 4], x: f64, y: f64) -> (f64, f64) {
    let (k1, k2, p1, p2) = (d[0], d[1], d[2], d[3]);
    let r2 = x * x + y * y;
    let f = 1.0 + k1 * r2 + k2 * r2 * r2;
    (
        f * x + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        f * y + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )
}

/// Ideal normalised coordinates of distorted pixel `(u, v)` of camera `[fx, fy, cx, cy]`
/// (fixed point to 1e-12; `None` when it does not converge).
pub fn undistort_pixel(cam: &[f64; 4], d: &[f64; 4], u: f64, v: f64) -> Option<(f64, f64)> {
    let (xd, yd) = ((u - cam[2]) / cam[0], (v - cam[3]) / cam[1]);
    let (mut x, mut y) = (xd, yd);
    for _ in 0..200 {
        let (px, py) = distort(d, x, y);
        let (ex, ey) = (px - xd, py - yd);
        if ex.abs() < 1e-13 && ey.abs() < 1e-13 {
            return Some((x, y));
        }
        x -= ex;
        y -= ey;
    }
    None
}

/// OpenCV's `undistortPoints` of one pixel with `P = K` (5 plain fixed-point iterations).
fn opencv_undistort_point(cam: &[f64; 4], d: &[f64; 4], u: f64, v: f64) -> (f64, f64) {
    let (x0, y0) = ((u - cam[2]) / cam[0], (v - cam[3]) / cam[1]);
    let (mut x, mut y) = (x0, y0);
    for _ in 0..5 {
        let r2 = x * x + y * y;
        let icdist = 1.0 / (1.0 + (d[1] * r2 + d[0]) * r2);
        let dx = 2.0 * d[2] * x * y + d[3] * (r2 + 2.0 * x * x);
        let dy = d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * x * y;
        x = (x0 - dx) * icdist;
        y = (y0 - dy) * icdist;
    }
    (cam[0] * x + cam[2], cam[1] * y + cam[3])
}

/// The undistorted pinhole `[fx, fy, cx, cy]` the adapter delivers (module docs).
pub fn undistorted_k(cam: &[f64; 4], d: &[f64; 4], w: usize, h: usize) -> [f64; 4] {
    let (sx, sy) = ((w - 1) as f64 / 8.0, (h - 1) as f64 / 8.0);
    let mut border = Vec::new();
    for j in 0..9 {
        for i in 0..9 {
            let on_x = i == 0 || i == 8;
            let on_y = j == 0 || j == 8;
            if (on_x || on_y) && !(on_x && on_y) {
                border.push(opencv_undistort_point(cam, d, i as f64 * sx, j as f64 * sy));
            }
        }
    }
    let lo_x = border.iter().map(|p| p.0).fold(f64::MAX, f64::min);
    let hi_x = border.iter().map(|p| p.0).fold(f64::MIN, f64::max);
    let lo_y = border.iter().map(|p| p.1).fold(f64::MAX, f64::min);
    let hi_y = border.iter().map(|p| p.1).fold(f64::MIN, f64::max);
    let (ccx, ccy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let s = [
        ccx / (cam[2] - lo_x),
        ccy / (cam[3] - lo_y),
        ccx / (hi_x - cam[2]),
        ccy / (hi_y - cam[3]),
    ]
    .into_iter()
    .fold(f64::MAX, f64::min);
    [cam[0] * s, cam[1] * s, ccx, ccy]
}

/// The source pixel (row-major index) output pixel `(u, v)` of `kp` takes by nearest
/// neighbour, `None` outside the image.
pub fn nearest_source(
    cam: &[f64; 4],
    d: &[f64; 4],
    kp: &[f64; 4],
    (u, v): (usize, usize),
    (w, h): (usize, usize),
) -> Option<usize> {
    let (x, y) = ((u as f64 - kp[2]) / kp[0], (v as f64 - kp[3]) / kp[1]);
    let (xd, yd) = distort(d, x, y);
    let (su, sv) = (cam[0] * xd + cam[2], cam[1] * yd + cam[3]);
    if !(su >= 0.0 && sv >= 0.0 && su <= (w - 1) as f64 && sv <= (h - 1) as f64) {
        return None;
    }
    Some((sv + 0.5).floor() as usize * w + (su + 0.5).floor() as usize)
}

/// The world ray through ideal normalised `(x, y)` of a camera at `pose`.
pub fn world_ray(pose: &geloc_core::WorldFromCam, x: f64, y: f64) -> Ray {
    Ray {
        origin: Point3::from(pose.translation()),
        dir: pose.apply_vector(&Vector3::new(x, y, 1.0)),
    }
}

/// Exact z-depth of the first surface along the ray through ideal `(x, y)` (0 on a miss or in
/// a hole).
pub fn ray_depth(scene: &Scene, pose: &geloc_core::WorldFromCam, x: f64, y: f64) -> f32 {
    match scene.cast(&world_ray(pose, x, y)) {
        Some(s) if !s.in_hole => s.hit.t as f32,
        _ => 0.0,
    }
}
