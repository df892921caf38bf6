//! A planar-safe PnP solver for n >= 4 correspondences (our documented alternative to SQPnP).
//!
//! Coplanar input breaks the four-control-point EPnP (the anchors measured 47 % of coplanar
//! 6-point samples above 5 deg with OpenCV) because its barycentric basis becomes singular. P3P
//! has no such problem: three points are always coplanar. This solver therefore starts from
//! several hypotheses that do not depend on the points' spatial spread:
//!
//! 1. P3P (Lambda Twist) on a deterministic, well-conditioned triple: the point farthest from
//!    the centroid, the point farthest from it, and the point maximising the triangle area;
//! 2. EPnP (which has the planar three-control-point case);
//!
//! refines every hypothesis with Levenberg-Marquardt on all points, and keeps the one with the
//! lowest squared reprojection error. It is not certified globally optimal like SQPnP, but the
//! P3P starts are exact on noise-free data whatever the geometry, and LM converges from them;
//! the tests check exact recovery on fully planar scenes.

use geloc_core::Intrinsics;
use nalgebra::Vector3;

use crate::pnp::bearing;
use crate::pnp::epnp::{epnp, principal_axes, COLLINEAR_RATIO};
use crate::pnp::p3p::p3p;
use crate::pnp::refine::{refine, RefineConfig};
use crate::pose::Pose;

/// Solve PnP on n >= 4 correspondences (any geometry except collinear/coincident points).
pub fn planar_safe_pnp(k: &Intrinsics, points: &[[f64; 3]], pixels: &[[f64; 2]]) -> Option<Pose> {
    let n = points.len();
    if n < 4 || pixels.len() != n {
        return None;
    }
    let (c, _, s) = principal_axes(points)?;
    if !(s[0] > 0.0) || s[1] <= COLLINEAR_RATIO * s[0] {
        return None;
    }
    let v = |i: usize| Vector3::from(points[i]);
    let far = |from: &Vector3<f64>| {
        (0..n)
            .max_by(|&a, &b| (v(a) - from).norm_squared().total_cmp(&(v(b) - from).norm_squared()))
    };
    let a = far(&c)?;
    let b = far(&v(a))?;
    let d_ab = v(b) - v(a);
    let cc = (0..n).max_by(|&i, &j| {
        d_ab.cross(&(v(i) - v(a)))
            .norm_squared()
            .total_cmp(&d_ab.cross(&(v(j) - v(a))).norm_squared())
    })?;
    let mut starts = p3p(
        &[bearing(k, &pixels[a]), bearing(k, &pixels[b]), bearing(k, &pixels[cc])],
        &[v(a), v(b), v(cc)],
    );
    if let Some(p) = epnp(k, points, pixels) {
        starts.push(p);
    }
    let cfg = RefineConfig { max_iterations: 30, ..RefineConfig::default() };
    starts
        .iter()
        .map(|p| refine(p, k, points, pixels, None, &cfg))
        .filter(|(_, e)| e.is_finite())
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(p, _)| p)
}
