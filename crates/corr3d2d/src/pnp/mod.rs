//! PnP solvers in f64: camera-1 points `X` and camera-2 pixels `x` to a pose `X2 = R X + t`.
//!
//! * [`epnp`]: EPnP (Lepetit et al. 2009) with the planar three-control-point case.
//! * [`p3p`]: Lambda Twist P3P.
//! * [`planar_safe`]: a solver for any n >= 4 that does not break on coplanar input.
//! * [`refine`]: Levenberg-Marquardt on the reprojection error over SE(3).

pub mod epnp;
pub mod p3p;
pub mod planar_safe;
pub mod refine;

use geloc_core::Intrinsics;
use nalgebra::Vector3;

/// Unit bearing vector of pixel (u, v) under `k`.
#[inline]
pub fn bearing(k: &Intrinsics, uv: &[f64; 2]) -> Vector3<f64> {
    Vector3::new((uv[0] - k.cx) / k.fx, (uv[1] - k.cy) / k.fy, 1.0).normalize()
}

/// Sum of squared reprojection errors of `pose` over the given points (infinity if any point
/// is behind camera 2).
pub fn sum_sq_reproj(
    pose: &crate::Pose,
    k: &Intrinsics,
    points: &[[f64; 3]],
    pixels: &[[f64; 2]],
) -> f64 {
    let mut s = 0.0;
    for (x, uv) in points.iter().zip(pixels) {
        match crate::pose::reproj_err2(pose, k, &Vector3::from(*x), uv) {
            Some(e) => s += e,
            None => return f64::INFINITY,
        }
    }
    s
}
