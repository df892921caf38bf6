//! The checker's view of one training view: what a training shard delivers (stride-8
//! camera-frame points with validity, K of the delivered image, camera-to-world pose) plus the
//! ids the report groups by.

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use geloc_corr3d2d::{unproject_grid, UnprojectConfig};

use crate::QaError;

/// One view as the checker sees it.
#[derive(Debug, Clone)]
pub struct GridView {
    /// Key `dataset/scene/frame`.
    pub key: String,
    /// Dataset name.
    pub dataset: String,
    /// Scene name.
    pub scene: String,
    /// Delivered image width.
    pub width: usize,
    /// Delivered image height.
    pub height: usize,
    /// Intrinsics of the delivered image (pixel-centre convention).
    pub k: Intrinsics,
    /// Camera-to-world pose.
    pub world_from_cam: WorldFromCam,
    /// Whether depth and translation are metric.
    pub metric: bool,
    /// Whether the view has depth (and so points).
    pub has_depth: bool,
    /// Grid rows (`height / 8`).
    pub rows: usize,
    /// Grid columns (`width / 8`).
    pub cols: usize,
    /// Row-major camera-frame points of grid point (r, c) = pixel (8c + 4, 8r + 4).
    pub points: Vec<[f64; 3]>,
    /// Row-major validity.
    pub valid: Vec<bool>,
}

impl GridView {
    /// A view from a full-resolution depth map (or none) unprojected on the stride-8 grid with
    /// `k`, exactly as the training-shard builder does.
    #[allow(clippy::too_many_arguments)]
    pub fn from_depth(
        key: &str,
        width: usize,
        height: usize,
        k: Intrinsics,
        world_from_cam: WorldFromCam,
        metric: bool,
        depth: Option<&DepthMap>,
    ) -> Result<Self, QaError> {
        let (dataset, scene) = split(key);
        let (rows, cols, points, valid) = match depth {
            Some(d) => {
                if d.width() != width || d.height() != height {
                    return Err(QaError::BadView {
                        key: key.into(),
                        detail: format!(
                            "depth is {}x{} but the image is {width}x{height}",
                            d.width(),
                            d.height()
                        ),
                    });
                }
                let g = unproject_grid(d, &k, &UnprojectConfig::default())?;
                (g.rows, g.cols, g.points, g.valid)
            }
            None => (0, 0, Vec::new(), Vec::new()),
        };
        Ok(Self {
            key: key.into(),
            dataset,
            scene,
            width,
            height,
            k,
            world_from_cam,
            metric,
            has_depth: depth.is_some(),
            rows,
            cols,
            points,
            valid,
        })
    }

    /// A view delivered by the training-shard reader (`geloc_train::TrainSet::view`).
    pub fn from_sample(s: &geloc_train::ViewSample) -> Result<Self, QaError> {
        let (dataset, scene) = split(&s.info.key);
        let n = s.rows * s.cols;
        if s.info.has_depth && (s.points.len() != n || s.valid.len() != n) {
            return Err(QaError::BadView {
                key: s.info.key.clone(),
                detail: format!(
                    "{} points / {} validity bytes for a {}x{} grid",
                    s.points.len(),
                    s.valid.len(),
                    s.rows,
                    s.cols
                ),
            });
        }
        Ok(Self {
            key: s.info.key.clone(),
            dataset,
            scene,
            width: s.bucket.width(),
            height: s.bucket.height(),
            k: s.k,
            world_from_cam: s.info.world_from_cam,
            metric: s.info.metric,
            has_depth: s.info.has_depth,
            rows: s.rows,
            cols: s.cols,
            points: s
                .points
                .iter()
                .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
                .collect(),
            valid: s.valid.iter().map(|&v| v != 0).collect(),
        })
    }

    /// Number of valid grid points.
    pub fn num_valid(&self) -> usize {
        self.valid.iter().filter(|&&v| v).count()
    }

    /// Fraction of the valid grid points whose grid neighbours (up, down, left, right, those
    /// inside the grid) are all valid: near 1 for dense depth (also with large invalid regions
    /// such as sky, whose border is a small part), near 0 for sparse depth such as lidar
    /// points, where valid points are isolated. 0 without valid points.
    pub fn dense_fraction(&self) -> f64 {
        let (rows, cols) = (self.rows, self.cols);
        let ok = |r: usize, c: usize| self.valid.get(r * cols + c).copied().unwrap_or(false);
        let (mut valid, mut dense) = (0usize, 0usize);
        for r in 0..rows {
            for c in 0..cols {
                if !ok(r, c) {
                    continue;
                }
                valid += 1;
                let up = r == 0 || ok(r - 1, c);
                let down = r + 1 == rows || ok(r + 1, c);
                let left = c == 0 || ok(r, c - 1);
                let right = c + 1 == cols || ok(r, c + 1);
                if up && down && left && right {
                    dense += 1;
                }
            }
        }
        if valid == 0 {
            0.0
        } else {
            dense as f64 / valid as f64
        }
    }

    /// Median z-depth of the valid grid points (NaN when there are none).
    pub fn median_depth(&self) -> f64 {
        let z: Vec<f64> =
            self.points.iter().zip(&self.valid).filter(|(_, &v)| v).map(|(p, _)| p[2]).collect();
        crate::check::median(z)
    }

    /// Whether the grid and the image size agree (points and validity of `rows * cols`).
    pub fn validate(&self) -> Result<(), QaError> {
        let bad = |detail: String| QaError::BadView { key: self.key.clone(), detail };
        self.k.validate().map_err(|e| bad(format!("intrinsics: {e}")))?;
        if self.has_depth {
            let n = self.rows * self.cols;
            if self.points.len() != n || self.valid.len() != n {
                return Err(bad(format!(
                    "{} points / {} flags for a {}x{} grid",
                    self.points.len(),
                    self.valid.len(),
                    self.rows,
                    self.cols
                )));
            }
            if self.rows > self.height / 8 || self.cols > self.width / 8 {
                return Err(bad(format!(
                    "grid {}x{} larger than the stride-8 grid of {}x{}",
                    self.rows, self.cols, self.width, self.height
                )));
            }
        }
        Ok(())
    }
}

/// (dataset, scene) of a key `dataset/scene/frame` (whole key as the scene when malformed).
fn split(key: &str) -> (String, String) {
    match key.split_once('/') {
        Some((d, rest)) => match rest.rsplit_once('/') {
            Some((s, _)) => (d.to_owned(), s.to_owned()),
            None => (d.to_owned(), rest.to_owned()),
        },
        None => (String::new(), key.to_owned()),
    }
}
