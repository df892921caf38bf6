//! EPnP (Lepetit, Moreno-Noguer, Fua, IJCV 2009) in f64, with the planar case.
//!
//! The points are expressed by barycentric coordinates of control points placed at the
//! centroid and along the principal axes (scaled by the axis standard deviation), so the
//! coordinates are plain projections and need no matrix inversion. The camera-frame control
//! points lie in the null space of the 2n x 3m system `M`; they are found from the smallest
//! eigenvectors of `M^T M` with the N = 1, 2, 3 linearisations of the paper, each followed by
//! Gauss-Newton on the control-point distances; the candidate with the smallest reprojection
//! error wins.
//!
//! Planar case (paper Sect. 3.4): when the smallest singular value of the centred points is
//! below [`PLANAR_RATIO`] times the largest, three control points in the plane are used
//! (9 unknowns, 3 distance constraints). OpenCV has no such case and fails on coplanar samples
//! (see the ransac anchors report). Collinear or coincident input returns `None`.

use geloc_core::Intrinsics;
use nalgebra::{
    Matrix3, Matrix4, Matrix6, SMatrix, SVector, SymmetricEigen, Vector3, Vector4, Vector6,
};

use crate::pnp::sum_sq_reproj;
use crate::pose::Pose;

/// Singular-value ratio s3 / s1 below which the planar variant is used (the anchors' bin edge).
pub const PLANAR_RATIO: f64 = 0.01;
/// Singular-value ratio s3 / s1 below which the four-control-point variant is not tried
/// (its barycentric coordinates would divide by ~0).
pub const FOUR_POINT_MIN_RATIO: f64 = 1e-7;
/// Singular-value ratio s2 / s1 below which the points count as collinear.
pub const COLLINEAR_RATIO: f64 = 1e-6;

/// Principal axes of a point set: centroid, axes (columns, descending), singular values
/// `sqrt(lambda_i / n)` (descending).
pub fn principal_axes(points: &[[f64; 3]]) -> Option<(Vector3<f64>, Matrix3<f64>, Vector3<f64>)> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + Vector3::from(*p)) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = Vector3::from(*p) - c;
        cov += d * d.transpose();
    }
    cov /= n;
    let eig = SymmetricEigen::new(cov);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = Matrix3::from_columns(&idx.map(|i| eig.eigenvectors.column(i).into_owned()));
    let s = Vector3::from(idx.map(|i| eig.eigenvalues[i].max(0.0).sqrt()));
    (c.iter().all(|v| v.is_finite()) && s.iter().all(|v| v.is_finite())).then_some((c, axes, s))
}

/// EPnP on n >= 4 correspondences. `None` for fewer points, collinear/coincident points or a
/// numerically failed solve.
pub fn epnp(k: &Intrinsics, points: &[[f64; 3]], pixels: &[[f64; 2]]) -> Option<Pose> {
    let n = points.len();
    if n < 4 || pixels.len() != n {
        return None;
    }
    let (c0, axes, s) = principal_axes(points)?;
    if !(s[0] > 0.0) || s[1] <= COLLINEAR_RATIO * s[0] {
        return None;
    }
    let planar = s[2] < PLANAR_RATIO * s[0];
    let four = if s[2] > FOUR_POINT_MIN_RATIO * s[0] {
        solve_variant(k, points, pixels, &c0, &axes, &s, 4)
    } else {
        None
    };
    if !planar {
        return four.map(|(_, p)| p);
    }
    // Near-planar: the planar variant drops the out-of-plane offsets, the general one is
    // ill-conditioned; keep whichever reprojects the input better.
    let three = solve_variant(k, points, pixels, &c0, &axes, &s, 3);
    match (three, four) {
        (Some(a), Some(b)) => Some(if b.0 < a.0 { b.1 } else { a.1 }),
        (a, b) => a.or(b).map(|(_, p)| p),
    }
}

/// EPnP with `m` control points (4 general, 3 planar): (sum of squared reprojection errors,
/// pose) of the best beta candidate.
fn solve_variant(
    k: &Intrinsics,
    points: &[[f64; 3]],
    pixels: &[[f64; 2]],
    c0: &Vector3<f64>,
    axes: &Matrix3<f64>,
    s: &Vector3<f64>,
    m: usize,
) -> Option<(f64, Pose)> {
    let c0 = *c0;
    let planar = m == 3;
    // World control points.
    let mut cw = vec![c0];
    for a in 0..m - 1 {
        cw.push(c0 + axes.column(a) * s[a]);
    }
    // Barycentric coordinates: alpha_{a+1} = (X - c0) . e_a / s_a, alpha_0 = 1 - sum.
    let alphas: Vec<[f64; 4]> = points
        .iter()
        .map(|p| {
            let d = Vector3::from(*p) - c0;
            let mut al = [0.0; 4];
            let mut sum = 0.0;
            for a in 0..m - 1 {
                al[a + 1] = d.dot(&axes.column(a)) / s[a];
                sum += al[a + 1];
            }
            al[0] = 1.0 - sum;
            al
        })
        .collect();
    // M^T M accumulated row by row (3m x 3m), in a fixed 12 x 12 matrix; for the planar
    // variant the unused dimensions get a huge diagonal so their eigenvalues are never among
    // the smallest.
    let dim = 3 * m;
    let mut mtm = SMatrix::<f64, 12, 12>::zeros();
    let mut r1 = SVector::<f64, 12>::zeros();
    let mut r2 = SVector::<f64, 12>::zeros();
    for (al, uv) in alphas.iter().zip(pixels) {
        let xn = (uv[0] - k.cx) / k.fx;
        let yn = (uv[1] - k.cy) / k.fy;
        for j in 0..m {
            r1[3 * j] = al[j];
            r1[3 * j + 2] = -al[j] * xn;
            r2[3 * j + 1] = al[j];
            r2[3 * j + 2] = -al[j] * yn;
        }
        mtm.ger(1.0, &r1, &r1, 1.0);
        mtm.ger(1.0, &r2, &r2, 1.0);
    }
    if !mtm.iter().all(|v| v.is_finite()) {
        return None;
    }
    let big = 1e6 * (mtm.trace() + 1.0);
    for d in dim..12 {
        mtm[(d, d)] = big;
    }
    let eig = SymmetricEigen::new(mtm);
    let mut order: [usize; 12] = std::array::from_fn(|i| i);
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let nv = if planar { 3 } else { 4 };
    let null: Vec<SVector<f64, 12>> =
        order.iter().take(nv).map(|&i| eig.eigenvectors.column(i).into_owned()).collect();

    // Control-point pairs and their world distances.
    let pairs: Vec<(usize, usize)> = (0..m).flat_map(|a| (a + 1..m).map(move |b| (a, b))).collect();
    let d2: Vec<f64> = pairs.iter().map(|&(a, b)| (cw[a] - cw[b]).norm_squared()).collect();
    // dv[p][k] = v_k[a] - v_k[b] for pair p.
    let dv: Vec<[Vector3<f64>; 4]> = pairs
        .iter()
        .map(|&(a, b)| {
            let mut row = [Vector3::zeros(); 4];
            for (slot, v) in row.iter_mut().zip(&null) {
                *slot = Vector3::new(
                    v[3 * a] - v[3 * b],
                    v[3 * a + 1] - v[3 * b + 1],
                    v[3 * a + 2] - v[3 * b + 2],
                );
            }
            row
        })
        .collect();

    let mut best: Option<(f64, Pose)> = None;
    let max_n = if planar { 2 } else { 3 };
    for nb in 1..=max_n {
        let Some(mut betas) = init_betas(nb, &dv, &d2) else { continue };
        gauss_newton_betas(&mut betas, nv, &dv, &d2);
        let Some(pose) = pose_from_betas(&betas, &null, &alphas, m, points) else { continue };
        let err = sum_sq_reproj(&pose, k, points, pixels);
        if err.is_finite() && best.as_ref().is_none_or(|(e, _)| err < *e) {
            best = Some((err, pose));
        }
    }
    best
}

/// Solve the `q x q` (q <= 6) least-squares normal equations `A^T A x = A^T y` given as rows of
/// `A` (first `q` entries used), with a tiny ridge for rank-deficient systems. Fixed-size, no
/// allocation.
fn least_squares(rows: &[[f64; 6]], y: &[f64], q: usize) -> Option<[f64; 6]> {
    let mut ata = Matrix6::<f64>::zeros();
    let mut aty = Vector6::<f64>::zeros();
    for (r, &yi) in rows.iter().zip(y) {
        for i in 0..q {
            aty[i] += r[i] * yi;
            for j in 0..q {
                ata[(i, j)] += r[i] * r[j];
            }
        }
    }
    let tr = (0..q).map(|i| ata[(i, i)]).sum::<f64>().max(1e-300);
    for i in 0..6 {
        ata[(i, i)] += if i < q { 1e-14 * tr } else { 1.0 };
    }
    let x = ata.cholesky()?.solve(&aty);
    let mut out = [0.0; 6];
    out[..q].copy_from_slice(&x.as_slice()[..q]);
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// As [`least_squares`] for `q <= 4` unknowns (the Gauss-Newton steps), in a 4 x 4 system.
fn least_squares4(rows: &[[f64; 6]], y: &[f64], q: usize) -> Option<[f64; 6]> {
    let mut ata = Matrix4::<f64>::zeros();
    let mut aty = Vector4::<f64>::zeros();
    for (r, &yi) in rows.iter().zip(y) {
        for i in 0..q {
            aty[i] += r[i] * yi;
            for j in 0..q {
                ata[(i, j)] += r[i] * r[j];
            }
        }
    }
    let tr = (0..q).map(|i| ata[(i, i)]).sum::<f64>().max(1e-300);
    for i in 0..4 {
        ata[(i, i)] += if i < q { 1e-14 * tr } else { 1.0 };
    }
    let x = ata.cholesky()?.solve(&aty);
    let mut out = [0.0; 6];
    out[..q].copy_from_slice(&x.as_slice()[..q]);
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Linearised initial betas for N = 1, 2, 3 null vectors.
fn init_betas(nb: usize, dv: &[[Vector3<f64>; 4]], d2: &[f64]) -> Option<[f64; 4]> {
    let mut betas = [0.0; 4];
    match nb {
        1 => {
            let (mut num, mut den) = (0.0, 0.0);
            for (p, &d) in dv.iter().zip(d2) {
                let q = p[0].norm_squared();
                num += d * q;
                den += q * q;
            }
            if !(den > 0.0) {
                return None;
            }
            betas[0] = (num / den).sqrt();
        }
        2 | 3 => {
            // Unknowns: products b_kl (k <= l) in lexicographic order.
            const P2: [(usize, usize); 3] = [(0, 0), (0, 1), (1, 1)];
            const P3: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
            let prods: &[(usize, usize)] = if nb == 2 { &P2 } else { &P3 };
            let mut rows = [[0.0; 6]; 6];
            for (row, p) in rows.iter_mut().zip(dv) {
                for (c, &(a, b)) in prods.iter().enumerate() {
                    row[c] = if a == b { p[a].norm_squared() } else { 2.0 * p[a].dot(&p[b]) };
                }
            }
            let sol = least_squares(&rows[..dv.len()], d2, prods.len())?;
            let sign = if sol[0] < 0.0 { -1.0 } else { 1.0 };
            betas[0] = (sign * sol[0]).max(0.0).sqrt();
            for (kk, beta) in betas.iter_mut().enumerate().take(nb).skip(1) {
                let diag = prods.iter().position(|&p| p == (kk, kk))?;
                let off = prods.iter().position(|&p| p == (0, kk))?;
                let bkk = sign * sol[diag];
                *beta = bkk.max(0.0).sqrt() * if sign * sol[off] < 0.0 { -1.0 } else { 1.0 };
            }
        }
        _ => return None,
    }
    betas.iter().all(|v| v.is_finite()).then_some(betas)
}

/// Gauss-Newton on `||sum_k beta_k dv_k||^2 = d^2` over all control-point pairs (5 steps),
/// on the first `nv` betas.
fn gauss_newton_betas(betas: &mut [f64; 4], nv: usize, dv: &[[Vector3<f64>; 4]], d2: &[f64]) {
    let residuals = |b: &[f64; 4], rows: &mut [[f64; 6]; 6], r: &mut [f64; 6]| -> f64 {
        let mut ss = 0.0;
        for (i, p) in dv.iter().enumerate() {
            let v: Vector3<f64> = (0..nv).fold(Vector3::zeros(), |a, kk| a + p[kk] * b[kk]);
            r[i] = v.norm_squared() - d2[i];
            ss += r[i] * r[i];
            for kk in 0..nv {
                rows[i][kk] = 2.0 * v.dot(&p[kk]);
            }
        }
        ss
    };
    let (mut rows, mut r) = ([[0.0; 6]; 6], [0.0; 6]);
    let mut cur = residuals(betas, &mut rows, &mut r);
    let scale: f64 = d2.iter().map(|d| d * d).sum();
    for _ in 0..5 {
        if cur <= 1e-28 * scale {
            return; // converged to rounding level
        }
        let Some(step) = least_squares4(&rows[..dv.len()], &r[..dv.len()], nv) else { return };
        let mut cand = *betas;
        for kk in 0..nv {
            cand[kk] -= step[kk];
        }
        let (mut rows2, mut r2) = ([[0.0; 6]; 6], [0.0; 6]);
        let next = residuals(&cand, &mut rows2, &mut r2);
        if !(next < cur) {
            return;
        }
        (*betas, rows, r, cur) = (cand, rows2, r2, next);
    }
}

/// Camera-frame points from betas, sign fixed to positive depth, then absolute orientation.
fn pose_from_betas(
    betas: &[f64],
    null: &[SVector<f64, 12>],
    alphas: &[[f64; 4]],
    m: usize,
    points: &[[f64; 3]],
) -> Option<Pose> {
    let mut cc = [Vector3::zeros(); 4];
    for (j, c) in cc.iter_mut().enumerate().take(m) {
        for (b, v) in betas.iter().zip(null) {
            *c += Vector3::new(v[3 * j], v[3 * j + 1], v[3 * j + 2]) * *b;
        }
    }
    let mut pc: Vec<Vector3<f64>> =
        alphas.iter().map(|al| (0..m).fold(Vector3::zeros(), |a, j| a + cc[j] * al[j])).collect();
    let mean_z = pc.iter().map(|p| p.z).sum::<f64>();
    if mean_z < 0.0 {
        pc.iter_mut().for_each(|p| *p = -*p);
    }
    absolute_orientation(points, &pc)
}

/// Rigid `R, t` minimising `sum |R X_i + t - Y_i|^2` (Kabsch / Umeyama without scale).
pub fn absolute_orientation(xs: &[[f64; 3]], ys: &[Vector3<f64>]) -> Option<Pose> {
    let n = xs.len();
    if n == 0 || ys.len() != n {
        return None;
    }
    let cx = xs.iter().fold(Vector3::zeros(), |a, p| a + Vector3::from(*p)) / n as f64;
    let cy = ys.iter().fold(Vector3::zeros(), |a, p| a + p) / n as f64;
    let mut h = Matrix3::zeros();
    for (x, y) in xs.iter().zip(ys) {
        h += (y - cy) * (Vector3::from(*x) - cx).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    let pose = Pose { r, t: cy - r * cx };
    pose.is_finite().then_some(pose)
}
