//! The OpenCV fisheye model (`cv::fisheye`, COLMAP `OPENCV_FISHEYE`) of the ScanNet++ DSLR and
//! its undistorted pinhole camera, as `cv::fisheye::estimateNewCameraMatrixForUndistortRectify`
//! (balance 0) chooses it (see [`super`] for the model and the rule).

use geloc_core::Intrinsics;

use super::UndistortError;

/// Newton iterations of the inverse fisheye model.
const NEWTON_ITERS: usize = 20;

/// An OpenCV fisheye camera in the pixel-centre convention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fisheye {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixel-centre convention.
    pub cx: f64,
    /// Principal point y, pixel-centre convention.
    pub cy: f64,
    /// `k1 k2 k3 k4`.
    pub k: [f64; 4],
}

impl Fisheye {
    /// Checks that the parameters are finite and the focal lengths positive.
    pub fn validate(&self) -> Result<(), UndistortError> {
        let all = [self.fx, self.fy, self.cx, self.cy, self.k[0], self.k[1], self.k[2], self.k[3]];
        if all.iter().any(|v| !v.is_finite()) || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(UndistortError::BadCamera(format!("parameters {all:?}")));
        }
        Ok(())
    }

    /// `theta_d` of `theta`.
    fn theta_d(&self, t: f64) -> f64 {
        let t2 = t * t;
        let [k1, k2, k3, k4] = self.k;
        t * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    }

    /// Pixel of the normalised pinhole coordinates `(a, b) = (x / z, y / z)`, `z > 0`.
    pub fn project_normalized(&self, a: f64, b: f64) -> (f64, f64) {
        self.project_scaled(a, b, self.radial_scale(a, b))
    }

    /// The factor `theta_d / r` of [`Fisheye::project_normalized`] (1 on the axis). It
    /// depends on `a` and `b` only through `hypot(a, b)`, so it is the same (bit for bit) at
    /// `(+-a, +-b)`.
    pub(super) fn radial_scale(&self, a: f64, b: f64) -> f64 {
        let r = a.hypot(b);
        if r < 1e-15 {
            1.0
        } else {
            self.theta_d(r.atan()) / r
        }
    }

    /// [`Fisheye::project_normalized`] given its [`Fisheye::radial_scale`] `s`.
    #[inline]
    pub(super) fn project_scaled(&self, a: f64, b: f64, s: f64) -> (f64, f64) {
        (self.fx * s * a + self.cx, self.fy * s * b + self.cy)
    }

    /// Normalised pinhole coordinates of pixel `(u, v)` (inverse of
    /// [`Fisheye::project_normalized`]); `None` when Newton's method does not reach a ray in
    /// front of the camera.
    pub fn unproject_normalized(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let (xd, yd) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let td = xd.hypot(yd);
        if td < 1e-15 {
            return Some((xd, yd));
        }
        let [k1, k2, k3, k4] = self.k;
        let mut t = td.min(std::f64::consts::FRAC_PI_2);
        for _ in 0..NEWTON_ITERS {
            let t2 = t * t;
            let f = self.theta_d(t) - td;
            let df = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
            if df.abs() < 1e-15 {
                return None;
            }
            t -= f / df;
        }
        if !(t.is_finite() && t > 0.0 && t < std::f64::consts::FRAC_PI_2) {
            return None;
        }
        if (self.theta_d(t) - td).abs() > 1e-9 * td.max(1.0) {
            return None;
        }
        let s = t.tan() / td;
        Some((xd * s, yd * s))
    }
}

/// The pinhole camera the fisheye image of size `width x height` is undistorted to (see the
/// documentation of [`super`]).
pub fn pinhole_for_fisheye(
    cam: &Fisheye,
    width: usize,
    height: usize,
) -> Result<Intrinsics, UndistortError> {
    cam.validate()?;
    let (w, h) = (width as f64, height as f64);
    let (hw, hh) = ((width / 2) as f64, (height / 2) as f64);
    let pts = [(hw, 0.0), (w, hh), (hw, h), (0.0, hh)];
    let mut und = [(0.0, 0.0); 4];
    for (o, &(u, v)) in und.iter_mut().zip(&pts) {
        *o = cam.unproject_normalized(u, v).ok_or_else(|| {
            UndistortError::BadCamera(format!("edge point ({u}, {v}) has no inverse"))
        })?;
    }
    let aspect = cam.fx / cam.fy;
    let cnx = und.iter().map(|p| p.0).sum::<f64>() / 4.0;
    let cny = und.iter().map(|p| p.1).sum::<f64>() / 4.0 * aspect;
    let ys: Vec<f64> = und.iter().map(|p| p.1 * aspect).collect();
    let minx = und.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let maxx = und.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let miny = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let maxy = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let f = [
        w * 0.5 / (cnx - minx),
        w * 0.5 / (maxx - cnx),
        h * 0.5 * aspect / (cny - miny),
        h * 0.5 * aspect / (maxy - cny),
    ]
    .into_iter()
    .fold(f64::NEG_INFINITY, f64::max);
    if !(f.is_finite() && f > 0.0) {
        return Err(UndistortError::BadCamera(format!("new focal length {f}")));
    }
    Intrinsics::new(f, f / aspect, (w - 1.0) / 2.0, (h - 1.0) / 2.0)
        .map_err(|e| UndistortError::BadCamera(e.to_string()))
}
