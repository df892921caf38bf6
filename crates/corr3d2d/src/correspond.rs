//! 3D-2D correspondence formation between two views for any relative pose.
//!
//! * [`project_to_view2`]: the pixel in view 2 of every grid point of view 1 under a
//!   [`Cam2FromCam1`] (the trainer's predicted pose or the ground truth). A projection is valid
//!   when the point is valid, lies in front of camera 2 (z > 0) and its pixel is inside the image,
//!   `u in [-0.5, W - 0.5)`, `v in [-0.5, H - 0.5)` (pixel-centre convention: the image covers
//!   those half-open ranges).
//! * [`gt_correspondences`]: projections that also pass a depth test against view 2's depth:
//!   the depth map is read at the **nearest pixel** `(floor(u + 0.5), floor(v + 0.5))` (no
//!   interpolation, so no mixing across depth edges), and the projection is kept when that depth
//!   `d` is valid and `|z2 - d| <= rel_tol * d`, where `z2` is the point's z in camera 2.
//! * [`overlap`]: the test in both directions (view 1 grid into view 2 and view 2 grid into
//!   view 1 with the inverse pose) and the overlap ratios: consistent points / valid points.

use geloc_core::{Cam2FromCam1, DepthMap, Intrinsics};
use nalgebra::Point3;

use crate::unproject::{unproject_grid, GridPoints, UnprojectConfig};
use crate::Corr3d2dError;

/// Projections of grid points into the other view.
#[derive(Debug, Clone, PartialEq)]
pub struct Projections {
    /// Pixel (u, v) of each grid point in the other view (NaN where not valid).
    pub pixels: Vec<[f64; 2]>,
    /// Depth of each point in the other camera (NaN where the point is invalid).
    pub depth: Vec<f64>,
    /// Valid: source point valid, in front of the camera, inside the image.
    pub valid: Vec<bool>,
}

impl Projections {
    /// Number of valid projections.
    pub fn num_valid(&self) -> usize {
        self.valid.iter().filter(|&&v| v).count()
    }
}

/// Depth-consistency test settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthTestConfig {
    /// Relative tolerance: keep when `|z2 - d| <= rel_tol * d`. Default 0.05.
    pub rel_tol: f64,
}

impl Default for DepthTestConfig {
    fn default() -> Self {
        Self { rel_tol: 0.05 }
    }
}

/// Whether pixel (u, v) lies inside a `width x height` image (pixel-centre convention).
#[inline]
pub fn inside_image(u: f64, v: f64, width: usize, height: usize) -> bool {
    u >= -0.5 && u < width as f64 - 0.5 && v >= -0.5 && v < height as f64 - 0.5
}

/// Project the grid points of view 1 into view 2 (`width2 x height2` pixels, intrinsics `k2`).
pub fn project_to_view2(
    points1: &GridPoints,
    pose: &Cam2FromCam1,
    k2: &Intrinsics,
    width2: usize,
    height2: usize,
) -> Result<Projections, Corr3d2dError> {
    k2.validate().map_err(|e| Corr3d2dError::InvalidIntrinsics(e.to_string()))?;
    if points1.points.len() != points1.valid.len() {
        return Err(Corr3d2dError::LengthMismatch {
            what: "GridPoints.valid vs points",
            expected: points1.points.len(),
            got: points1.valid.len(),
        });
    }
    let n = points1.points.len();
    let mut out = Projections {
        pixels: vec![[f64::NAN; 2]; n],
        depth: vec![f64::NAN; n],
        valid: vec![false; n],
    };
    for (i, (p, &ok)) in points1.points.iter().zip(&points1.valid).enumerate() {
        if !ok {
            continue;
        }
        let q = pose.apply(&Point3::new(p[0], p[1], p[2]));
        out.depth[i] = q.z;
        if let Some(px) = k2.project(&q) {
            out.pixels[i] = [px.x, px.y];
            out.valid[i] = inside_image(px.x, px.y, width2, height2);
        }
    }
    Ok(out)
}

/// Ground-truth correspondences from view 1 into view 2: [`project_to_view2`] plus the depth
/// test against `depth2` (nearest pixel, relative tolerance; see the module docs).
pub fn gt_correspondences(
    points1: &GridPoints,
    pose: &Cam2FromCam1,
    k2: &Intrinsics,
    depth2: &DepthMap,
    cfg: &DepthTestConfig,
) -> Result<Projections, Corr3d2dError> {
    if !cfg.rel_tol.is_finite() || cfg.rel_tol < 0.0 {
        return Err(Corr3d2dError::InvalidConfig {
            field: "DepthTestConfig.rel_tol",
            value: cfg.rel_tol.to_string(),
            reason: "must be finite and >= 0",
        });
    }
    let mut proj = project_to_view2(points1, pose, k2, depth2.width(), depth2.height())?;
    for i in 0..proj.valid.len() {
        if !proj.valid[i] {
            continue;
        }
        let [u, v] = proj.pixels[i];
        // Inside-image check above guarantees u + 0.5 in [0, W), so the casts are in range.
        let (pu, pv) = ((u + 0.5).floor() as usize, (v + 0.5).floor() as usize);
        proj.valid[i] = match depth2.get(pu, pv) {
            Some(d) => {
                let d = f64::from(d);
                (proj.depth[i] - d).abs() <= cfg.rel_tol * d
            }
            None => false,
        };
    }
    Ok(proj)
}

/// Depth-tested correspondences and overlap in both directions.
#[derive(Debug, Clone, PartialEq)]
pub struct Overlap {
    /// View-1 grid points into view 2.
    pub corr_1to2: Projections,
    /// View-2 grid points into view 1.
    pub corr_2to1: Projections,
    /// Consistent view-1 points / valid view-1 points (0 when there are none).
    pub ratio_1to2: f64,
    /// Consistent view-2 points / valid view-2 points (0 when there are none).
    pub ratio_2to1: f64,
}

/// One view: depth map and intrinsics.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// Z-depth map of the view.
    pub depth: &'a DepthMap,
    /// Intrinsics of the view.
    pub k: &'a Intrinsics,
}

/// Ground-truth correspondences and overlap ratios of a pair, both ways.
pub fn overlap(
    view1: View<'_>,
    view2: View<'_>,
    cam2_from_cam1: &Cam2FromCam1,
    unproject: &UnprojectConfig,
    test: &DepthTestConfig,
) -> Result<Overlap, Corr3d2dError> {
    let g1 = unproject_grid(view1.depth, view1.k, unproject)?;
    let g2 = unproject_grid(view2.depth, view2.k, unproject)?;
    let corr_1to2 = gt_correspondences(&g1, cam2_from_cam1, view2.k, view2.depth, test)?;
    let inv: Cam2FromCam1 = cam2_from_cam1.inverse().relabel();
    let corr_2to1 = gt_correspondences(&g2, &inv, view1.k, view1.depth, test)?;
    let ratio = |c: &Projections, g: &GridPoints| {
        let nv = g.num_valid();
        if nv == 0 {
            0.0
        } else {
            c.num_valid() as f64 / nv as f64
        }
    };
    Ok(Overlap {
        ratio_1to2: ratio(&corr_1to2, &g1),
        ratio_2to1: ratio(&corr_2to1, &g2),
        corr_1to2,
        corr_2to1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn plane(w: usize, h: usize, z: f32) -> DepthMap {
        DepthMap::from_f32(w, h, vec![z; w * h]).unwrap().0
    }

    #[test]
    fn identity_pose_maps_grid_to_itself_and_full_overlap() {
        let (w, h) = (64, 48);
        let d = plane(w, h, 3.0);
        let k = Intrinsics::new(50.0, 50.0, 31.5, 23.5).unwrap();
        let id = Cam2FromCam1::identity();
        let o = overlap(
            View { depth: &d, k: &k },
            View { depth: &d, k: &k },
            &id,
            &UnprojectConfig::default(),
            &DepthTestConfig::default(),
        )
        .unwrap();
        assert_eq!(o.ratio_1to2, 1.0);
        assert_eq!(o.ratio_2to1, 1.0);
        let g = unproject_grid(&d, &k, &UnprojectConfig::default()).unwrap();
        for i in 0..g.points.len() {
            let (u, v) = g.pixel_of(i);
            let [pu, pv] = o.corr_1to2.pixels[i];
            assert!((pu - u as f64).abs() < 1e-9 && (pv - v as f64).abs() < 1e-9);
        }
    }

    #[test]
    fn depth_test_and_cheirality() {
        let (w, h) = (64, 48);
        let d1 = plane(w, h, 4.0);
        let k = Intrinsics::new(50.0, 50.0, 31.5, 23.5).unwrap();
        let g = unproject_grid(&d1, &k, &UnprojectConfig::default()).unwrap();
        // Camera 2 moved 1 m back: points at z2 = 5; view-2 depth 4 (occluder) fails a 5 %
        // test, depth 5 passes.
        let back =
            Cam2FromCam1::from_rt(&Matrix3::identity(), &Vector3::new(0.0, 0.0, 1.0)).unwrap();
        let occl = gt_correspondences(&g, &back, &k, &d1, &DepthTestConfig::default()).unwrap();
        assert_eq!(occl.num_valid(), 0);
        let d5 = plane(w, h, 5.0);
        let ok = gt_correspondences(&g, &back, &k, &d5, &DepthTestConfig::default()).unwrap();
        assert_eq!(ok.num_valid(), g.num_valid());
        let loose = gt_correspondences(&g, &back, &k, &d1, &DepthTestConfig { rel_tol: 0.3 });
        assert_eq!(loose.unwrap().num_valid(), g.num_valid());
        // Turned around (180 deg about y): everything behind camera 2.
        let flip = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, -1.0));
        let behind = Cam2FromCam1::from_rt(&flip, &Vector3::zeros()).unwrap();
        let p = project_to_view2(&g, &behind, &k, w, h).unwrap();
        assert_eq!(p.num_valid(), 0);
        assert!(p.depth.iter().all(|&z| z < 0.0));
    }

    #[test]
    fn image_bounds_are_half_open() {
        assert!(inside_image(-0.5, -0.5, 10, 10));
        assert!(!inside_image(9.5, 0.0, 10, 10));
        assert!(inside_image(9.499, 9.499, 10, 10));
        assert!(!inside_image(f64::NAN, 0.0, 10, 10));
    }
}
