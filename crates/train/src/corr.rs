//! Ground-truth 3D-2D correspondences of a delivered pair, on the stride-8 grids.
//!
//! For each grid point i of view 1 (row-major, pixel (8c + 4, 8r + 4)):
//! 1. projection ([`geloc_corr3d2d::project_to_view2`]): `X2 = cam2_from_cam1 * X1`, pixel
//!    `(u, v) = K2 X2`; `in_image` when the point is valid, `z2 > 0` and
//!    `u in [-0.5, W2 - 0.5)`, `v in [-0.5, H2 - 0.5)`;
//! 2. depth test, at stride-8 resolution (the shards hold view 2's depth only on its grid):
//!    the nearest pixel `(floor(u + 0.5), floor(v + 0.5))` lies in grid cell
//!    `(r2, c2) = (floor(v + 0.5) / 8, floor(u + 0.5) / 8)`; `depth_ok` when view 2's grid
//!    point of that cell is valid with z-depth `d` and `|z2 - d| <= rel_tol * d`.
//!
//! Pixels are NaN where the point is invalid or behind camera 2.

use geloc_core::{Cam2FromCam1, Intrinsics};
use geloc_corr3d2d::{project_to_view2, DepthTestConfig, GridPoints};

use crate::TrainError;

/// A delivered stride-8 grid (borrowed): `rows * cols * 3` f32 points and `rows * cols`
/// validity bytes.
#[derive(Debug, Clone, Copy)]
pub struct Grid<'a> {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Row-major xyz.
    pub points: &'a [f32],
    /// Row-major validity (non-zero = valid).
    pub valid: &'a [u8],
}

/// Correspondences of view 1's grid points in view 2 (row-major over view 1's grid).
#[derive(Debug, Clone, PartialEq)]
pub struct Correspondences {
    /// Pixel (u, v) in view 2 (NaN where not projectable).
    pub pixels: Vec<[f32; 2]>,
    /// Valid point, in front of camera 2, inside view 2's image.
    pub in_image: Vec<u8>,
    /// `in_image` and the stride-8 depth test passed.
    pub depth_ok: Vec<u8>,
}

impl Correspondences {
    /// Number of correspondences that pass the depth test.
    pub fn num_depth_ok(&self) -> usize {
        self.depth_ok.iter().filter(|&&b| b != 0).count()
    }
}

/// Correspondences of `g1` in view 2 (grid `g2`, intrinsics `k2` of the delivered image).
pub fn correspondences(
    g1: &Grid<'_>,
    g2: &Grid<'_>,
    cam2_from_cam1: &Cam2FromCam1,
    k2: &Intrinsics,
    cfg: &DepthTestConfig,
) -> Result<Correspondences, TrainError> {
    let n = g1.rows * g1.cols;
    let mut pixels = vec![0f32; 2 * n];
    let mut in_image = vec![0u8; n];
    let mut depth_ok = vec![0u8; n];
    correspondences_into(
        g1,
        g2,
        cam2_from_cam1,
        k2,
        cfg,
        &mut pixels,
        &mut in_image,
        &mut depth_ok,
    )?;
    let pixels = pixels.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
    Ok(Correspondences { pixels, in_image, depth_ok })
}

/// [`correspondences`] into caller buffers (`2n`, `n`, `n` for `n = g1.rows * g1.cols`).
#[allow(clippy::too_many_arguments)]
pub fn correspondences_into(
    g1: &Grid<'_>,
    g2: &Grid<'_>,
    cam2_from_cam1: &Cam2FromCam1,
    k2: &Intrinsics,
    cfg: &DepthTestConfig,
    pixels: &mut [f32],
    in_image: &mut [u8],
    depth_ok: &mut [u8],
) -> Result<(), TrainError> {
    let n = g1.rows * g1.cols;
    let n2 = g2.rows * g2.cols;
    let sizes_ok = g1.points.len() == 3 * n
        && g1.valid.len() == n
        && g2.points.len() == 3 * n2
        && g2.valid.len() == n2
        && pixels.len() == 2 * n
        && in_image.len() == n
        && depth_ok.len() == n;
    if !sizes_ok {
        return Err(TrainError::Batch("correspondence buffers do not match the grids".into()));
    }
    if !cfg.rel_tol.is_finite() || cfg.rel_tol < 0.0 {
        return Err(TrainError::Option(format!("depth test rel_tol {} must be >= 0", cfg.rel_tol)));
    }
    let gp = GridPoints {
        rows: g1.rows,
        cols: g1.cols,
        points: g1
            .points
            .chunks_exact(3)
            .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
            .collect(),
        valid: g1.valid.iter().map(|&b| b != 0).collect(),
    };
    let (w2, h2) = (g2.cols * 8, g2.rows * 8);
    let proj = project_to_view2(&gp, cam2_from_cam1, k2, w2, h2)?;
    for i in 0..n {
        let [u, v] = proj.pixels[i];
        pixels[2 * i] = u as f32;
        pixels[2 * i + 1] = v as f32;
        in_image[i] = u8::from(proj.valid[i]);
        depth_ok[i] = 0;
        if !proj.valid[i] {
            continue;
        }
        // Inside the image: floor(u + 0.5) in [0, w2), so the cell is inside the grid.
        let (pu, pv) = ((u + 0.5).floor() as usize, (v + 0.5).floor() as usize);
        let j = (pv / 8).min(g2.rows - 1) * g2.cols + (pu / 8).min(g2.cols - 1);
        if g2.valid[j] != 0 {
            let d = f64::from(g2.points[3 * j + 2]);
            depth_ok[i] = u8::from((proj.depth[i] - d).abs() <= cfg.rel_tol * d);
        }
    }
    Ok(())
}
