//! Waymo v1 lidar range images to world-frame points (first return only).
//!
//! For each `Laser` of a `Frame` with a non-empty `ri_return1.range_image_compressed`:
//! the zlib `MatrixFloat` `[H, W, 4]` is decompressed (channel 0 = range in metres; a cell is
//! a return iff its range is finite and > 0); row `i` gets the inclination
//! `incl[H - 1 - i]` where `incl` is the calibration's explicit `beam_inclinations` when
//! present (stored ascending, as Waymo's `frame_utils` reverses them) or else the uniform
//! `min + (k + 0.5) / H (max - min)` (`range_image_utils.compute_inclination`); column `j`
//! of `W` gets the azimuth `((W - j - 0.5) / W * 2 - 1) π - atan2(E[1][0], E[0][0])`
//! (`compute_range_image_polar`, `E` the lidar extrinsic). The sensor-frame point
//! `r (cos az cos inc, sin az cos inc, sin inc)` goes to the vehicle frame by `E` and to the
//! world by the cell's vehicle→global pose: the TOP lidar's per-pixel pose image
//! (`range_image_pose_compressed`, `[H, W, 6]` = roll, pitch, yaw, x, y, z with
//! `R = Rz(yaw) Ry(pitch) Rx(roll)`), which undoes the ego motion during its rolling sweep,
//! or `Frame.pose` for range images without one (Waymo's "virtual" range images, built in the
//! frame's vehicle frame). The second return is never used.

use nalgebra::{Matrix3, Matrix4, Point3, Vector3};

use crate::error::ErrorKind;
use crate::formats::waymo_proto::{decompress_matrix_float, Frame, LaserCalibration, Transform};
use crate::limits::Limits;

/// World-frame lidar points of one frame and what produced them.
#[derive(Debug, Clone, Default)]
pub struct LidarPoints {
    /// Points in the global (world) frame, metres.
    pub points: Vec<Point3<f64>>,
    /// Lasers that contributed a first-return range image.
    pub lasers_used: usize,
    /// Of those, lasers placed with a per-pixel pose image.
    pub with_pixel_pose: usize,
    /// The range-image grid of each laser used (for surface reconstruction).
    pub grids: Vec<RangeGrid>,
}

/// A pose-image value's bits and its rotation and translation (`None`: unusable values).
type PoseCacheEntry = ([u32; 6], Option<Rt>);

/// A rigid transform as plain arrays: rotation rows `r` and translation `t`.
#[derive(Debug, Clone, Copy)]
struct Rt {
    r: [[f64; 3]; 3],
    t: [f64; 3],
}

impl Rt {
    /// The rotation and translation of a rigid 4x4.
    fn of(m: &Matrix4<f64>) -> Self {
        let row = |k: usize| [m[(k, 0)], m[(k, 1)], m[(k, 2)]];
        Rt { r: [row(0), row(1), row(2)], t: [m[(0, 3)], m[(1, 3)], m[(2, 3)]] }
    }

    /// `R x + t` with the operations of nalgebra's `Matrix3 * Vector3 + Vector3` (its
    /// product accumulates column by column: `(r0 x0 + r1 x1) + r2 x2` per row, then `+ t`),
    /// so the same bits.
    #[inline(always)]
    fn apply(&self, x: [f64; 3]) -> [f64; 3] {
        let (r, t) = (&self.r, &self.t);
        [
            r[0][0] * x[0] + r[0][1] * x[1] + r[0][2] * x[2] + t[0],
            r[1][0] * x[0] + r[1][1] * x[1] + r[1][2] * x[2] + t[1],
            r[2][0] * x[0] + r[2][1] * x[1] + r[2][2] * x[2] + t[2],
        ]
    }
}

/// Which point each range-image cell produced.
#[derive(Debug, Clone, Default)]
pub struct RangeGrid {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// Per cell (row-major): index into [`LidarPoints::points`] and the range, or `None`.
    pub cells: Vec<Option<(u32, f32)>>,
}

impl RangeGrid {
    /// The cell at (row, col), if it holds a return.
    pub fn get(&self, row: usize, col: usize) -> Option<(u32, f32)> {
        if row >= self.height || col >= self.width {
            return None;
        }
        self.cells.get(row * self.width + col).copied().flatten()
    }
}

/// The inclinations of a laser's `height` rows, top row first.
pub fn row_inclinations(cal: &LaserCalibration, height: usize) -> Result<Vec<f64>, ErrorKind> {
    let mut incl = if cal.beam_inclinations.is_empty() {
        let (lo, hi) = match (cal.beam_inclination_min, cal.beam_inclination_max) {
            (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo < hi => (lo, hi),
            other => {
                return Err(ErrorKind::Invalid(format!(
                    "laser {:?}: no beam_inclinations and an unusable [min, max] = {other:?}",
                    cal.name
                )))
            }
        };
        (0..height).map(|k| lo + (k as f64 + 0.5) / height as f64 * (hi - lo)).collect()
    } else {
        if cal.beam_inclinations.len() != height {
            return Err(ErrorKind::Invalid(format!(
                "laser {:?}: {} beam_inclinations for a range image of {height} rows",
                cal.name,
                cal.beam_inclinations.len()
            )));
        }
        if !cal.beam_inclinations.iter().all(|v| v.is_finite()) {
            return Err(ErrorKind::Invalid(format!(
                "laser {:?}: non-finite inclination",
                cal.name
            )));
        }
        cal.beam_inclinations.clone()
    };
    incl.reverse();
    Ok(incl)
}

/// A rigid 4x4 from a `Transform`, checking 16 finite values and a `[0 0 0 1]` last row.
pub fn rigid_matrix(t: Option<&Transform>, what: &str) -> Result<Matrix4<f64>, ErrorKind> {
    let m = t
        .and_then(Transform::matrix)
        .ok_or_else(|| ErrorKind::Invalid(format!("{what}: missing or not 16 values")))?;
    let mm = Matrix4::from_fn(|r, c| m[r][c]);
    if !mm.iter().all(|v| v.is_finite()) {
        return Err(ErrorKind::Invalid(format!("{what}: non-finite value")));
    }
    let last = mm.row(3);
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(ErrorKind::Invalid(format!("{what}: last row is not [0 0 0 1]")));
    }
    let r: Matrix3<f64> = mm.fixed_view::<3, 3>(0, 0).into();
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-6 || r.determinant() <= 0.0 {
        return Err(ErrorKind::Invalid(format!("{what}: rotation not orthonormal ({err:.2e})")));
    }
    Ok(mm)
}

/// Vehicle→global of one pose-image cell `[roll, pitch, yaw, x, y, z]`.
pub fn pose_from_rpy_xyz(v: &[f32]) -> Option<Matrix4<f64>> {
    let [roll, pitch, yaw, x, y, z] = <[f32; 6]>::try_from(v).ok()?.map(f64::from);
    if ![roll, pitch, yaw, x, y, z].iter().all(|a| a.is_finite()) {
        return None;
    }
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(rz * ry * rx));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(x, y, z));
    Some(m)
}

/// World points of every first-return range image of `frame` (calibrations from `cals`).
/// A laser without range image contributes nothing; a malformed one is an error.
pub fn frame_points(
    frame: &Frame,
    cals: &[LaserCalibration],
    limits: &Limits,
) -> Result<LidarPoints, ErrorKind> {
    let mut out = LidarPoints::default();
    frame_points_into(&mut out, frame, cals, limits)?;
    Ok(out)
}

/// [`frame_points`] into `out`, reusing its buffers (points and grid cells) from frame to
/// frame; after an error its content is unspecified (refill it before use).
pub fn frame_points_into(
    out: &mut LidarPoints,
    frame: &Frame,
    cals: &[LaserCalibration],
    limits: &Limits,
) -> Result<(), ErrorKind> {
    out.points.clear();
    out.lasers_used = 0;
    out.with_pixel_pose = 0;
    // The grids' cell buffers are kept for reuse (the first `used` are this frame's).
    let mut used = 0;
    for laser in &frame.lasers {
        let Some(ri) = laser.ri_return1.as_ref() else { continue };
        let Some(bytes) = ri.range_image_compressed.as_deref().filter(|b| !b.is_empty()) else {
            continue;
        };
        let name = laser.name.unwrap_or(0);
        let cal = cals.iter().find(|c| c.name == Some(name)).ok_or_else(|| {
            ErrorKind::Invalid(format!("laser {name}: no LaserCalibration in the context"))
        })?;
        let (dims, data) = decompress_matrix_float(bytes, limits)?;
        let [h, w, ch] = <[usize; 3]>::try_from(dims.as_slice()).map_err(|_| {
            ErrorKind::Invalid(format!("laser {name}: range image shape {dims:?}, want [H, W, 4]"))
        })?;
        if ch < 1 || h == 0 || w == 0 {
            return Err(ErrorKind::Invalid(format!("laser {name}: range image shape {dims:?}")));
        }
        let incl = row_inclinations(cal, h)?;
        let ext = rigid_matrix(cal.extrinsic.as_ref(), &format!("laser {name} extrinsic"))?;
        let pose_image = match ri.range_image_pose_compressed.as_deref() {
            Some(b) if !b.is_empty() => {
                let (pd, pv) = decompress_matrix_float(b, limits)?;
                if pd != [h, w, 6] {
                    return Err(ErrorKind::Invalid(format!(
                        "laser {name}: pose image shape {pd:?}, want [{h}, {w}, 6]"
                    )));
                }
                Some(pv)
            }
            _ => None,
        };
        let frame_pose = if pose_image.is_none() {
            Some(rigid_matrix(frame.pose.as_ref(), "Frame.pose")?)
        } else {
            None
        };
        let ext_rt = Rt::of(&ext);
        let az_corr = ext[(1, 0)].atan2(ext[(0, 0)]);
        let (sin_az, cos_az): (Vec<f64>, Vec<f64>) = (0..w)
            .map(|j| {
                let az = ((w - j) as f64 - 0.5) / w as f64 * 2.0 * std::f64::consts::PI
                    - std::f64::consts::PI
                    - az_corr;
                az.sin_cos()
            })
            .unzip();
        limits.check_items("lidar points", out.points.len() as u64 + (h * w) as u64)?;
        // At most one point per cell (checked against the limits above): no reallocation.
        out.points.reserve(h * w);
        if out.grids.len() <= used {
            out.grids.push(RangeGrid::default());
        }
        let grid = &mut out.grids[used];
        used += 1;
        grid.height = h;
        grid.width = w;
        grid.cells.clear();
        grid.cells.resize(h * w, None);
        let frame_rt = frame_pose.map(|m| Rt::of(&m));
        // The pose of the last cell seen in each column, keyed by its six values' bits: the
        // lasers fire a column at once, so a column's cells share one pose and its sines and
        // cosines are computed once (the same values, so the same points).
        let mut col_pose: Vec<Option<PoseCacheEntry>> = vec![None; w];
        for (i, inc) in incl.iter().enumerate() {
            let (si, ci) = inc.sin_cos();
            for j in 0..w {
                let cell = i * w + j;
                let r = f64::from(data[cell * ch]);
                if !r.is_finite() || r <= 0.0 {
                    continue;
                }
                let p_v = ext_rt.apply([cos_az[j] * ci * r, sin_az[j] * ci * r, si * r]);
                let pose = match (&pose_image, frame_rt) {
                    (Some(pv), _) => {
                        let Some(vals) = pv.get(cell * 6..cell * 6 + 6) else { continue };
                        let mut key = [0u32; 6];
                        for (k, v) in key.iter_mut().zip(vals) {
                            *k = v.to_bits();
                        }
                        match col_pose.get_mut(j) {
                            Some(Some((k, rt))) if *k == key => *rt,
                            Some(slot) => {
                                let rt = pose_from_rpy_xyz(vals).map(|m| Rt::of(&m));
                                *slot = Some((key, rt));
                                rt
                            }
                            None => None,
                        }
                    }
                    (None, rt) => rt,
                };
                let Some(pose) = pose else { continue };
                let idx = u32::try_from(out.points.len())
                    .map_err(|_| ErrorKind::Invalid("more than 2^32 lidar points".into()))?;
                grid.cells[cell] = Some((idx, r as f32));
                let [x, y, z] = pose.apply(p_v);
                out.points.push(Point3::new(x, y, z));
            }
        }
        out.lasers_used += 1;
        out.with_pixel_pose += usize::from(pose_image.is_some());
    }
    out.grids.truncate(used);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_explicit_inclinations() {
        let cal = LaserCalibration {
            name: Some(2),
            beam_inclination_min: Some(-0.4),
            beam_inclination_max: Some(0.4),
            ..Default::default()
        };
        let r = row_inclinations(&cal, 4).unwrap();
        // Cell centres -0.3, -0.1, 0.1, 0.3, top row first.
        for (a, b) in r.iter().zip([0.3, 0.1, -0.1, -0.3]) {
            assert!((a - b).abs() < 1e-15);
        }
        let cal = LaserCalibration { beam_inclinations: vec![-0.2, 0.0, 0.1], ..cal };
        assert_eq!(row_inclinations(&cal, 3).unwrap(), vec![0.1, 0.0, -0.2]);
        assert!(row_inclinations(&cal, 4).is_err());
    }

    #[test]
    fn rpy_pose_is_zyx() {
        // yaw 90 degrees: vehicle x axis -> global y axis.
        let m = pose_from_rpy_xyz(&[0.0, 0.0, std::f32::consts::FRAC_PI_2, 1.0, 2.0, 3.0]).unwrap();
        let p = m * nalgebra::Vector4::new(1.0, 0.0, 0.0, 1.0);
        assert!((p - nalgebra::Vector4::new(1.0, 3.0, 3.0, 1.0)).norm() < 1e-6);
        // pitch +90 degrees (about y): x -> -z.
        let m = pose_from_rpy_xyz(&[0.0, std::f32::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let p = m * nalgebra::Vector4::new(1.0, 0.0, 0.0, 0.0);
        assert!((p - nalgebra::Vector4::new(0.0, 0.0, -1.0, 0.0)).norm() < 1e-6);
        assert!(pose_from_rpy_xyz(&[f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]).is_none());
    }
}
