//! P3P: Lambda Twist (Persson & Nordberg, ECCV 2018), f64.
//!
//! Input: three unit bearing vectors `b_i` (camera 2) and three camera-1 points `X_i`. Output:
//! up to four poses with `lambda_i b_i = R X_i + t`, `lambda_i > 0`. The method diagonalises
//! the pencil of the two conics of the squared-distance equations with one root of a cubic,
//! solves two quadratics, and Gauss-Newton-refines the depths before recovering R from the
//! triangle frames. Degenerate (coincident or collinear) triples return no pose.

use nalgebra::{Matrix3, Vector3};

use crate::pose::Pose;

/// Solve P3P. `bearings` must be unit vectors. Returns 0..=4 poses.
pub fn p3p(bearings: &[Vector3<f64>; 3], points: &[Vector3<f64>; 3]) -> Vec<Pose> {
    let mut out = Vec::with_capacity(4);
    p3p_into(bearings, points, &mut out);
    out
}

/// As [`p3p`], appending to `out` (which is cleared first) to avoid allocation in loops.
pub fn p3p_into(bearings: &[Vector3<f64>; 3], points: &[Vector3<f64>; 3], out: &mut Vec<Pose>) {
    out.clear();
    let [y1, y2, y3] = bearings;
    let [x1, x2, x3] = points;
    let d12 = x1 - x2;
    let d13 = x1 - x3;
    let d23 = x2 - x3;
    let n = d12.cross(&d13);
    // Collinear or coincident triple: the frame below is singular.
    let scale = d12.norm_squared().max(d13.norm_squared()).max(1e-300);
    if n.norm_squared() <= 1e-20 * scale * scale {
        return;
    }
    let (a12, a13, a23) = (d12.norm_squared(), d13.norm_squared(), d23.norm_squared());
    let (b12, b13, b23) = (y1.dot(y2), y1.dot(y3), y2.dot(y3));

    let d1 =
        Matrix3::new(a23, -a23 * b12, 0.0, -a23 * b12, a23 - a12, a12 * b23, 0.0, a12 * b23, -a12);
    let d2 =
        Matrix3::new(a23, 0.0, -a23 * b13, 0.0, -a13, a13 * b23, -a23 * b13, a13 * b23, a23 - a13);
    let adj = |m: &Matrix3<f64>| {
        Matrix3::from_columns(&[
            m.column(1).cross(&m.column(2)),
            m.column(2).cross(&m.column(0)),
            m.column(0).cross(&m.column(1)),
        ])
    };
    let (dx1, dx2) = (adj(&d1), adj(&d2));
    // det(D1 + g D2) = c3 g^3 + c2 g^2 + c1 g + c0.
    let c3 = d2.column(0).dot(&dx2.column(0));
    let c2 = d1.component_mul(&dx2).sum();
    let c1 = d2.component_mul(&dx1).sum();
    let c0 = d1.column(0).dot(&dx1.column(0));
    if c3.abs() < 1e-300 || !c3.is_finite() {
        return;
    }
    let Some(gamma) = cubic_one_root(c2 / c3, c1 / c3, c0 / c3) else { return };
    let d0 = d1 + d2 * gamma;
    let Some((e0, e1, sig1, sig2)) = eig3x3_known0(&d0) else { return };
    let ratio = -sig2 / sig1;
    if !(ratio >= 0.0) {
        return;
    }
    let mut s = ratio.sqrt();
    let xx = Matrix3::from_columns(&[d12, d13, n]);
    let Some(xx_inv) = xx.try_inverse() else { return };
    for _ in 0..2 {
        let u = Vector3::new(e0[0] - s * e1[0], e0[1] - s * e1[1], e0[2] - s * e1[2]);
        s = -s;
        // u . (l1, l2, l3) = 0: express the larger-coefficient depth by the other two.
        let by_l2 = u[0].abs() < u[1].abs();
        if (by_l2 && u[1] == 0.0) || (!by_l2 && u[0] == 0.0) {
            continue;
        }
        let (w0, w1, a, b, c) = if by_l2 {
            let (w0, w1) = (-u[0] / u[1], -u[2] / u[1]);
            (
                w0,
                w1,
                -a13 * w1 * w1 + 2.0 * a13 * b23 * w1 - a13 + a23,
                2.0 * a13 * b23 * w0 - 2.0 * a23 * b13 - 2.0 * a13 * w0 * w1,
                -a13 * w0 * w0 + a23,
            )
        } else {
            let (w0, w1) = (-u[1] / u[0], -u[2] / u[0]);
            (
                w0,
                w1,
                (a13 - a12) * w1 * w1 + 2.0 * a12 * b13 * w1 - a12,
                -2.0 * a13 * b12 * w1 + 2.0 * a12 * b13 * w0 - 2.0 * w0 * w1 * (a12 - a13),
                (a13 - a12) * w0 * w0 - 2.0 * a13 * b12 * w0 + a13,
            )
        };
        let disc = b * b - 4.0 * a * c;
        if !(disc >= -1e-12) || a == 0.0 {
            continue;
        }
        let sq = disc.max(0.0).sqrt();
        let tau0 = if b > 0.0 { 2.0 * c / (-b - sq) } else { 2.0 * c / (-b + sq) };
        let taus = [tau0, c / (a * tau0)];
        let ntau = if disc < 1e-12 { 1 } else { 2 };
        for &tau in taus.iter().take(ntau) {
            if !(tau > 0.0) {
                continue;
            }
            let (mut l1, mut l2, mut l3);
            if by_l2 {
                let den = tau * (tau - 2.0 * b13) + 1.0;
                if !(den > 0.0) {
                    continue;
                }
                l1 = (a13 / den).sqrt();
                l3 = tau * l1;
                l2 = w0 * l1 + w1 * l3;
                if l2 < 0.0 {
                    continue;
                }
            } else {
                let den = tau * (tau - 2.0 * b23) + 1.0;
                if !(den > 0.0) {
                    continue;
                }
                l2 = (a23 / den).sqrt();
                l3 = tau * l2;
                l1 = w0 * l2 + w1 * l3;
                if l1 < 0.0 {
                    continue;
                }
            }
            refine_depths(&mut l1, &mut l2, &mut l3, [a12, a13, a23], [b12, b13, b23]);
            let v1 = y1 * l1 - y2 * l2;
            let v2 = y1 * l1 - y3 * l3;
            let yy = Matrix3::from_columns(&[v1, v2, v1.cross(&v2)]);
            let r = yy * xx_inv;
            let t = y1 * l1 - r * x1;
            let pose = Pose { r, t };
            if pose.is_finite() {
                out.push(pose);
            }
        }
    }
}

/// One real root of `g^3 + b g^2 + c g + d`, polished with one Newton step.
fn cubic_one_root(b: f64, c: f64, d: f64) -> Option<f64> {
    let p = c - b * b / 3.0;
    let q = (2.0 * b * b * b - 9.0 * b * c) / 27.0 + d;
    let disc = q * q / 4.0 + p * p * p / 27.0;
    let mut g = if disc > 0.0 {
        let s = disc.sqrt();
        (-q * 0.5 + s).cbrt() + (-q * 0.5 - s).cbrt() - b / 3.0
    } else {
        if p >= 0.0 {
            return None;
        }
        let arg = (3.0 * q / (2.0 * p) * (-3.0 / p).sqrt()).clamp(-1.0, 1.0);
        2.0 * (-p / 3.0).sqrt() * (arg.acos() / 3.0).cos() - b / 3.0
    };
    let f = g * g * g + b * g * g + c * g + d;
    let df = 3.0 * g * g + 2.0 * b * g + c;
    if df != 0.0 {
        g -= f / df;
    }
    g.is_finite().then_some(g)
}

/// Eigen-decomposition of a symmetric 3x3 matrix with a known zero eigenvalue: the two other
/// eigenvalues (|sig1| >= |sig2|) and their unit eigenvectors.
fn eig3x3_known0(m: &Matrix3<f64>) -> Option<(Vector3<f64>, Vector3<f64>, f64, f64)> {
    let p1 = -m[(0, 0)] - m[(1, 1)] - m[(2, 2)];
    let p0 = -m[(0, 1)] * m[(0, 1)] - m[(0, 2)] * m[(0, 2)] - m[(1, 2)] * m[(1, 2)]
        + m[(0, 0)] * (m[(1, 1)] + m[(2, 2)])
        + m[(1, 1)] * m[(2, 2)];
    let disc = (p1 * p1 / 4.0 - p0).max(0.0).sqrt();
    let (mut s1, mut s2) = (-p1 / 2.0 + disc, -p1 / 2.0 - disc);
    if s1.abs() < s2.abs() {
        std::mem::swap(&mut s1, &mut s2);
    }
    let vec = |s: f64| {
        let c = s * s + m[(0, 0)] * m[(1, 1)] - s * (m[(0, 0)] + m[(1, 1)]) - m[(0, 1)] * m[(0, 1)];
        let a1 = (s * m[(0, 2)] + m[(0, 1)] * m[(1, 2)] - m[(0, 2)] * m[(1, 1)]) / c;
        let a2 = (s * m[(1, 2)] + m[(0, 1)] * m[(0, 2)] - m[(0, 0)] * m[(1, 2)]) / c;
        Vector3::new(a1, a2, 1.0).normalize()
    };
    let (e0, e1) = (vec(s1), vec(s2));
    (s1 != 0.0 && e0.iter().chain(e1.iter()).all(|v| v.is_finite())).then_some((e0, e1, s1, s2))
}

/// Gauss-Newton on the three squared-distance equations
/// `l_i^2 + l_j^2 - 2 b_ij l_i l_j = a_ij` (at most 5 steps, stops when no longer improving).
fn refine_depths(l1: &mut f64, l2: &mut f64, l3: &mut f64, a: [f64; 3], b: [f64; 3]) {
    let [a12, a13, a23] = a;
    let [b12, b13, b23] = b;
    let res = |l1: f64, l2: f64, l3: f64| {
        Vector3::new(
            l1 * l1 + l2 * l2 - 2.0 * b12 * l1 * l2 - a12,
            l1 * l1 + l3 * l3 - 2.0 * b13 * l1 * l3 - a13,
            l2 * l2 + l3 * l3 - 2.0 * b23 * l2 * l3 - a23,
        )
    };
    let mut r = res(*l1, *l2, *l3);
    for _ in 0..5 {
        if r.norm_squared() < 1e-28 * (a12 + a13 + a23).powi(2) {
            break;
        }
        let j = Matrix3::new(
            2.0 * (*l1 - b12 * *l2),
            2.0 * (*l2 - b12 * *l1),
            0.0,
            2.0 * (*l1 - b13 * *l3),
            0.0,
            2.0 * (*l3 - b13 * *l1),
            0.0,
            2.0 * (*l2 - b23 * *l3),
            2.0 * (*l3 - b23 * *l2),
        );
        let Some(ji) = j.try_inverse() else { break };
        let d = ji * r;
        let (n1, n2, n3) = (*l1 - d[0], *l2 - d[1], *l3 - d[2]);
        let rn = res(n1, n2, n3);
        if !(rn.norm_squared() < r.norm_squared()) {
            break;
        }
        (*l1, *l2, *l3, r) = (n1, n2, n3, rn);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn recovers_a_known_pose_among_solutions() {
        let r = *Rotation3::from_euler_angles(0.3, -0.2, 0.7).matrix();
        let t = Vector3::new(0.2, -0.4, 1.5);
        let xs = [
            Vector3::new(1.0, 0.5, 4.0),
            Vector3::new(-1.2, 0.3, 5.0),
            Vector3::new(0.1, -1.0, 6.0),
        ];
        let bs = xs.map(|x| (r * x + t).normalize());
        let sols = p3p(&bs, &xs);
        assert!(!sols.is_empty() && sols.len() <= 4);
        let best =
            sols.iter().map(|p| (p.r - r).norm() + (p.t - t).norm()).fold(f64::INFINITY, f64::min);
        assert!(best < 1e-9, "best {best}");
        for p in &sols {
            // Every solution reproduces the bearings.
            for (x, b) in xs.iter().zip(&bs) {
                assert!(((p.r * x + p.t).normalize() - b).norm() < 1e-6);
            }
        }
    }

    #[test]
    fn collinear_points_give_nothing() {
        let xs =
            [Vector3::new(0.0, 0.0, 4.0), Vector3::new(1.0, 0.0, 4.0), Vector3::new(2.0, 0.0, 4.0)];
        let bs = xs.map(|x| x.normalize());
        assert!(p3p(&bs, &xs).is_empty());
    }
}
