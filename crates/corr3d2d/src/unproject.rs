//! Stride-8 unprojection: a depth map and its intrinsics into camera-frame 3D points.
//!
//! Grid point (r, c) reads the depth at exactly the pixel `geloc_core::grid::grid_pixel(r, c)`
//! = (8c + 4, 8r + 4) (no interpolation) and unprojects it with the same K, so the point
//! projects back to that pixel. Points are stored row-major (`index = r * cols + c`), one per
//! grid cell; a cell is valid when its depth is present (> 0) and inside
//! `[min_depth, max_depth]`. Invalid cells hold the origin and `valid = false`.

use geloc_core::grid::{grid_pixel, grid_shape};
use geloc_core::{DepthMap, Intrinsics};

use crate::Corr3d2dError;

/// Depth range accepted by [`unproject_grid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnprojectConfig {
    /// Smallest accepted z-depth, metres (inclusive). Default 1e-3.
    pub min_depth: f64,
    /// Largest accepted z-depth, metres (inclusive). Default `f64::INFINITY`.
    pub max_depth: f64,
}

impl Default for UnprojectConfig {
    fn default() -> Self {
        Self { min_depth: 1e-3, max_depth: f64::INFINITY }
    }
}

/// Camera-frame 3D points on the stride-8 grid of one view.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPoints {
    /// Grid rows (`height / 8`).
    pub rows: usize,
    /// Grid columns (`width / 8`).
    pub cols: usize,
    /// Row-major points, metres, camera frame (origin where invalid).
    pub points: Vec<[f64; 3]>,
    /// Row-major validity.
    pub valid: Vec<bool>,
}

impl GridPoints {
    /// Number of valid points.
    pub fn num_valid(&self) -> usize {
        self.valid.iter().filter(|&&v| v).count()
    }

    /// The grid pixel (u, v) of flat index `i` (row-major), from `geloc_core::grid`.
    pub fn pixel_of(&self, i: usize) -> (usize, usize) {
        let cols = self.cols.max(1);
        grid_pixel(i / cols, i % cols)
    }
}

/// Unproject the stride-8 grid of `depth` with intrinsics `k`.
///
/// Errors: invalid intrinsics, or a config with a non-finite / negative `min_depth` or
/// `max_depth < min_depth`. Deterministic: the output depends only on the inputs.
pub fn unproject_grid(
    depth: &DepthMap,
    k: &Intrinsics,
    cfg: &UnprojectConfig,
) -> Result<GridPoints, Corr3d2dError> {
    k.validate().map_err(|e| Corr3d2dError::InvalidIntrinsics(e.to_string()))?;
    if !cfg.min_depth.is_finite() || cfg.min_depth < 0.0 {
        return Err(Corr3d2dError::InvalidConfig {
            field: "UnprojectConfig.min_depth",
            value: cfg.min_depth.to_string(),
            reason: "must be finite and >= 0",
        });
    }
    if cfg.max_depth.is_nan() || cfg.max_depth < cfg.min_depth {
        return Err(Corr3d2dError::InvalidConfig {
            field: "UnprojectConfig.max_depth",
            value: cfg.max_depth.to_string(),
            reason: "must be >= min_depth",
        });
    }
    let (rows, cols) = grid_shape(depth.width(), depth.height());
    let mut points = Vec::with_capacity(rows * cols);
    let mut valid = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for c in 0..cols {
            let (u, v) = grid_pixel(r, c);
            match depth.get(u, v).map(f64::from) {
                Some(z) if z >= cfg.min_depth && z <= cfg.max_depth => {
                    let p = k.unproject(u as f64, v as f64, z);
                    points.push([p.x, p.y, p.z]);
                    valid.push(true);
                }
                _ => {
                    points.push([0.0; 3]);
                    valid.push(false);
                }
            }
        }
    }
    Ok(GridPoints { rows, cols, points, valid })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn points_project_back_to_their_grid_pixel() {
        let (w, h) = (32, 24);
        let data: Vec<f32> = (0..w * h).map(|i| 1.0 + (i % 7) as f32 * 0.5).collect();
        let (mut d, _) = DepthMap::from_f32(w, h, data).unwrap();
        // Invalidate grid pixel (r=1, c=2) = (20, 12), and put one out of range at (r=0,c=0).
        d.data_mut()[12 * w + 20] = 0.0;
        d.data_mut()[4 * w + 4] = 100.0;
        let k = Intrinsics::new(30.0, 28.0, 15.5, 11.5).unwrap();
        let g =
            unproject_grid(&d, &k, &UnprojectConfig { min_depth: 0.5, max_depth: 50.0 }).unwrap();
        assert_eq!((g.rows, g.cols), (3, 4));
        assert!(!g.valid[0] && !g.valid[4 + 2]);
        assert_eq!(g.num_valid(), 10);
        for i in 0..12 {
            if !g.valid[i] {
                continue;
            }
            let (u, v) = g.pixel_of(i);
            let p = g.points[i];
            assert_eq!(p[2], f64::from(d.get(u, v).unwrap()));
            let q = k.project(&Point3::new(p[0], p[1], p[2])).unwrap();
            assert!((q.x - u as f64).abs() < 1e-9 && (q.y - v as f64).abs() < 1e-9);
        }
    }

    #[test]
    fn rejects_bad_config() {
        let d = DepthMap::zeros(16, 16);
        let k = Intrinsics { fx: 10.0, fy: 10.0, cx: 8.0, cy: 8.0 };
        let bad = UnprojectConfig { min_depth: 2.0, max_depth: 1.0 };
        assert!(unproject_grid(&d, &k, &bad).is_err());
        let bad_k = Intrinsics { fx: -1.0, ..k };
        assert!(unproject_grid(&d, &bad_k, &UnprojectConfig::default()).is_err());
        assert_eq!(unproject_grid(&d, &k, &UnprojectConfig::default()).unwrap().num_valid(), 0);
    }
}
