//! Analytic primitives (bounded planes, oriented boxes, spheres) and ray intersection.
//!
//! Rays are `origin + t * dir` with `dir` *not* normalised: the renderer uses the camera-frame
//! direction `((u - cx) / fx, (v - cy) / fy, 1)` rotated into the world, so the ray parameter
//! `t` of a hit is exactly its z-depth in that camera. All maths is f64.

use nalgebra::{Matrix3, Point3, Vector3};

/// A ray `origin + t * dir` (dir need not be unit length).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Ray origin (world).
    pub origin: Point3<f64>,
    /// Ray direction (world, any positive length).
    pub dir: Vector3<f64>,
}

/// A ray-surface intersection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// Unit surface normal (world), facing the ray origin.
    pub normal: Vector3<f64>,
    /// 2D surface coordinates (metres) for texturing.
    pub uv: [f64; 2],
}

/// A geometric primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A two-sided rectangle: points `origin + a u_axis + b v_axis` with |a| <= half_u,
    /// |b| <= half_v. `u_axis` and `v_axis` are orthonormal.
    Quad {
        /// Centre of the rectangle.
        origin: Point3<f64>,
        /// First in-plane unit axis.
        u_axis: Vector3<f64>,
        /// Second in-plane unit axis (orthogonal to `u_axis`).
        v_axis: Vector3<f64>,
        /// Half extent along `u_axis`, metres.
        half_u: f64,
        /// Half extent along `v_axis`, metres.
        half_v: f64,
    },
    /// An oriented box: local point `q` maps to the world as `center + rotation q`,
    /// and the box is |q_k| <= half_k.
    Cuboid {
        /// Box centre (world).
        center: Point3<f64>,
        /// Local-to-world rotation (orthonormal).
        rotation: Matrix3<f64>,
        /// Half extents along the local axes, metres.
        half: Vector3<f64>,
    },
    /// A sphere.
    Sphere {
        /// Centre (world).
        center: Point3<f64>,
        /// Radius, metres (> 0).
        radius: f64,
    },
}

impl Shape {
    /// A quad spanned by two (not necessarily unit, but orthogonal) half-edge vectors.
    pub fn quad(origin: Point3<f64>, half_edge_u: Vector3<f64>, half_edge_v: Vector3<f64>) -> Self {
        Shape::Quad {
            origin,
            u_axis: half_edge_u.normalize(),
            v_axis: half_edge_v.normalize(),
            half_u: half_edge_u.norm(),
            half_v: half_edge_v.norm(),
        }
    }

    /// A box rotated by `yaw` radians about the world z axis.
    pub fn yawed_box(center: Point3<f64>, half: Vector3<f64>, yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        let rotation = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        Shape::Cuboid { center, rotation, half }
    }

    /// A bounding sphere (centre, radius) of the primitive.
    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        match *self {
            Shape::Quad { origin, half_u, half_v, .. } => (origin, half_u.hypot(half_v)),
            Shape::Cuboid { center, half, .. } => (center, half.norm()),
            Shape::Sphere { center, radius } => (center, radius),
        }
    }

    /// Nearest intersection with `t > t_min`, if any.
    pub fn intersect(&self, ray: &Ray, t_min: f64) -> Option<Hit> {
        match *self {
            Shape::Quad { origin, u_axis, v_axis, half_u, half_v } => {
                let n = u_axis.cross(&v_axis);
                let denom = n.dot(&ray.dir);
                if denom.abs() < 1e-15 {
                    return None;
                }
                let t = n.dot(&(origin - ray.origin)) / denom;
                if !ahead(t, t_min) {
                    return None;
                }
                let local = ray.origin + ray.dir * t - origin;
                let (a, b) = (local.dot(&u_axis), local.dot(&v_axis));
                if a.abs() > half_u || b.abs() > half_v {
                    return None;
                }
                let normal = if denom > 0.0 { -n } else { n };
                Some(Hit { t, normal, uv: [a, b] })
            }
            Shape::Cuboid { center, rotation, half } => {
                intersect_box(ray, t_min, &center, &rotation, &half)
            }
            Shape::Sphere { center, radius } => {
                let oc = ray.origin - center;
                let a = ray.dir.dot(&ray.dir);
                let b = oc.dot(&ray.dir);
                let c = oc.dot(&oc) - radius * radius;
                let disc = b * b - a * c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let mut t = (-b - sq) / a;
                if !ahead(t, t_min) {
                    t = (-b + sq) / a;
                    if !ahead(t, t_min) {
                        return None;
                    }
                }
                let n = (ray.origin + ray.dir * t - center) / radius;
                let normal = if n.dot(&ray.dir) > 0.0 { -n } else { n };
                let uv = [radius * n.y.atan2(n.x), radius * n.z.clamp(-1.0, 1.0).asin()];
                Some(Hit { t, normal, uv })
            }
        }
    }

    /// Unsigned distance from `p` to the primitive's surface (an independent check that a
    /// point reconstructed from depth lies on the scene geometry).
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        match *self {
            Shape::Quad { origin, u_axis, v_axis, half_u, half_v } => {
                let d = p - origin;
                let a = (d.dot(&u_axis).abs() - half_u).max(0.0);
                let b = (d.dot(&v_axis).abs() - half_v).max(0.0);
                let h = d.dot(&u_axis.cross(&v_axis));
                (a * a + b * b + h * h).sqrt()
            }
            Shape::Cuboid { center, rotation, half } => {
                let q = rotation.transpose() * (p - center);
                let d = q.abs() - half;
                let outside = d.map(|x| x.max(0.0)).norm();
                let inside = d.max().min(0.0);
                (outside + inside).abs()
            }
            Shape::Sphere { center, radius } => ((p - center).norm() - radius).abs(),
        }
    }

    /// Whether `p` lies strictly inside a solid primitive (quads have no inside).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        match *self {
            Shape::Quad { .. } => false,
            Shape::Cuboid { center, rotation, half } => {
                let q = rotation.transpose() * (p - center);
                q.x.abs() < half.x && q.y.abs() < half.y && q.z.abs() < half.z
            }
            Shape::Sphere { center, radius } => (p - center).norm() < radius,
        }
    }
}

/// Whether `t` is a usable hit parameter (false for NaN).
fn ahead(t: f64, t_min: f64) -> bool {
    t > t_min
}

/// Slab test in the box's local frame.
fn intersect_box(
    ray: &Ray,
    t_min: f64,
    center: &Point3<f64>,
    rotation: &Matrix3<f64>,
    half: &Vector3<f64>,
) -> Option<Hit> {
    let rt = rotation.transpose();
    let o = rt * (ray.origin - center);
    let d = rt * ray.dir;
    let mut t_near = f64::NEG_INFINITY;
    let mut t_far = f64::INFINITY;
    let mut near_axis = 0usize;
    let mut far_axis = 0usize;
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if o[k].abs() > half[k] {
                return None;
            }
            continue;
        }
        let t1 = (-half[k] - o[k]) / d[k];
        let t2 = (half[k] - o[k]) / d[k];
        let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
        if lo > t_near {
            t_near = lo;
            near_axis = k;
        }
        if hi < t_far {
            t_far = hi;
            far_axis = k;
        }
    }
    if t_near > t_far {
        return None;
    }
    let (t, axis) = if t_near > t_min {
        (t_near, near_axis)
    } else if t_far > t_min {
        (t_far, far_axis)
    } else {
        return None;
    };
    let q = o + d * t;
    let mut n_local = Vector3::zeros();
    n_local[axis] = if d[axis] > 0.0 { -1.0 } else { 1.0 };
    let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
    Some(Hit { t, normal: rotation * n_local, uv: [q[i], q[j]] })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray { origin: Point3::new(o[0], o[1], o[2]), dir: Vector3::new(d[0], d[1], d[2]) }
    }

    #[test]
    fn sphere_hit_distance() {
        let s = Shape::Sphere { center: Point3::new(0.0, 0.0, 5.0), radius: 1.0 };
        // Unnormalised direction: t scales inversely with |dir|.
        let h = s.intersect(&ray([0.0; 3], [0.0, 0.0, 2.0]), 1e-9).unwrap();
        assert!((h.t - 2.0).abs() < 1e-12);
        assert!((h.normal - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!(s.intersect(&ray([0.0; 3], [0.0, 1.0, 0.0]), 1e-9).is_none());
    }

    #[test]
    fn rotated_box_hit() {
        let b = Shape::yawed_box(
            Point3::new(4.0, 0.0, 0.0),
            Vector3::new(1.0, 1.0, 1.0),
            std::f64::consts::FRAC_PI_4,
        );
        // Rotated 45 degrees: the nearest corner along x sits at 4 - sqrt(2).
        let h = b.intersect(&ray([0.0; 3], [1.0, 0.0, 0.0]), 1e-9).unwrap();
        assert!((h.t - (4.0 - 2f64.sqrt())).abs() < 1e-12, "{}", h.t);
        assert!(b.surface_distance(&Point3::new(h.t, 0.0, 0.0)) < 1e-12);
        assert!(b.contains(&Point3::new(4.0, 0.0, 0.0)));
    }

    #[test]
    fn quad_bounds_and_two_sided() {
        let q =
            Shape::quad(Point3::origin(), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 2.0, 0.0));
        let h = q.intersect(&ray([0.5, 1.5, 3.0], [0.0, 0.0, -1.0]), 1e-9).unwrap();
        assert!((h.t - 3.0).abs() < 1e-12 && h.normal.z > 0.0);
        let h = q.intersect(&ray([0.5, 1.5, -3.0], [0.0, 0.0, 1.0]), 1e-9).unwrap();
        assert!(h.normal.z < 0.0);
        assert!(q.intersect(&ray([1.5, 0.0, 3.0], [0.0, 0.0, -1.0]), 1e-9).is_none());
    }

    proptest::proptest! {
        /// A ray from outside aimed at a point of a solid's surface hits at or before that
        /// point, and the hit lies on the surface.
        #[test]
        fn rays_hit_surfaces_where_aimed(
            yaw in 0.0f64..std::f64::consts::TAU, hx in 0.2f64..2.0, hy in 0.2f64..2.0, hz in 0.2f64..2.0,
            a in -1.0f64..1.0, b in -1.0f64..1.0, face in 0usize..6,
            ox in -1.0f64..1.0, oy in -1.0f64..1.0, oz in -1.0f64..1.0, radius in 0.1f64..3.0,
        ) {
            let center = Point3::new(1.0, -2.0, 0.5);
            let shape = Shape::yawed_box(center, Vector3::new(hx, hy, hz), yaw);
            let Shape::Cuboid { rotation, half, .. } = shape else { unreachable!() };
            // A point on face `face` of the box, in local coordinates.
            let (k, sign) = (face % 3, if face < 3 { 1.0 } else { -1.0 });
            let mut q = Vector3::new(a * half.x, b * half.y, a * b * half.z);
            q[k] = sign * half[k];
            let target = center + rotation * q;
            let origin = center + Vector3::new(ox, oy, oz).normalize() * 20.0;
            let ray = Ray { origin, dir: (target - origin) * 0.5 };
            let h = shape.intersect(&ray, 1e-9).unwrap();
            proptest::prop_assert!(h.t <= 2.0 + 1e-9);
            proptest::prop_assert!(shape.surface_distance(&(origin + ray.dir * h.t)) < 1e-9);

            let sphere = Shape::Sphere { center, radius };
            let on = center + Vector3::new(a, b, ox).try_normalize(1e-3).unwrap_or(Vector3::x()) * radius;
            let ray = Ray { origin, dir: on - origin };
            let h = sphere.intersect(&ray, 1e-9).unwrap();
            proptest::prop_assert!(h.t <= 1.0 + 1e-9);
            proptest::prop_assert!(sphere.surface_distance(&(origin + ray.dir * h.t)) < 1e-9);
        }
    }
}
