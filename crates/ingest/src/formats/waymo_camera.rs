//! Waymo camera-side geometry: undistorting a camera image to the pinhole model of its own
//! intrinsics, and z-buffered projection of world points into a pinhole camera.
//!
//! Undistortion: Waymo images are distorted with the OpenCV model `[k1, k2, p1, p2, k3]` of
//! `CameraCalibration.intrinsic`. The undistorted image has the same size and the same
//! `fx, fy, cx, cy` (pixel-centre convention); output pixel `(u, v)` samples the source at
//! `K · distort(K⁻¹ (u, v, 1))` bilinearly (the forward model, so no iteration is needed);
//! pixels whose source falls outside the image are black. Projection: a point is kept when
//! its camera-frame z exceeds [`MIN_Z`]; pixel `(round(u), round(v))` of the pinhole
//! projection receives it, and the nearest point wins (a z-buffer, unlike DUSt3R's
//! last-write-wins). Unfilled pixels stay 0 (invalid).

use geloc_core::convert::waymo::Distortion;
use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use nalgebra::Point3;

use crate::store::Rgb8;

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

/// The pinhole (undistorted) image of `img` for intrinsics `k` and distortion `d`.
pub fn undistort(img: &Rgb8, k: &Intrinsics, d: &Distortion) -> Rgb8 {
    let (w, h) = (img.width as usize, img.height as usize);
    let mut out = vec![0u8; w * h * 3];
    let src = &img.data;
    for v in 0..h {
        for u in 0..w {
            let (xd, yd) = distort(d, (u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy);
            let (su, sv) = (k.fx * xd + k.cx, k.fy * yd + k.cy);
            let (u0, v0) = (su.floor(), sv.floor());
            if u0.is_nan() || v0.is_nan() || u0 < 0.0 || v0 < 0.0 {
                continue;
            }
            if u0 + 1.0 >= w as f64 || v0 + 1.0 >= h as f64 {
                continue;
            }
            let (a, b) = (su - u0, sv - v0);
            let (iu, iv) = (u0 as usize, v0 as usize);
            for c in 0..3 {
                let px = |uu: usize, vv: usize| f64::from(src[3 * (vv * w + uu) + c]);
                let val = (1.0 - a) * (1.0 - b) * px(iu, iv)
                    + a * (1.0 - b) * px(iu + 1, iv)
                    + (1.0 - a) * b * px(iu, iv + 1)
                    + a * b * px(iu + 1, iv + 1);
                out[3 * (v * w + u) + c] = val.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Rgb8 { width: img.width, height: img.height, data: out }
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
    let cam_from_world = world_from_cam.inverse();
    let mut depth = DepthMap::zeros(w, h);
    let data = depth.data_mut();
    let (wf, hf) = (w as f64, h as f64);
    for p in points {
        let q = cam_from_world.apply(p);
        if q.z.is_nan() || q.z <= MIN_Z {
            continue;
        }
        let u = (k.fx * q.x / q.z + k.cx + 0.5).floor();
        let v = (k.fy * q.y / q.z + k.cy + 0.5).floor();
        if u.is_nan() || v.is_nan() || u < 0.0 || v < 0.0 || u >= wf || v >= hf {
            continue;
        }
        let cell = &mut data[v as usize * w + u as usize];
        let z = q.z as f32;
        if *cell == 0.0 || z < *cell {
            *cell = z;
        }
    }
    let filled = data.iter().filter(|&&z| z > 0.0).count();
    (depth, filled)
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
