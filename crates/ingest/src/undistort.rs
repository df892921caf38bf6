//! Undistortion of OpenCV-fisheye (COLMAP `OPENCV_FISHEYE`) images to a pinhole camera, as
//! the ScanNet++ toolkit (`dslr/undistort.py`) and DUSt3R (`preprocess_scannetpp.py`) do it,
//! with the half-pixel slips of the latter fixed.
//!
//! **Camera model** (OpenCV `cv::fisheye`, equidistant with a polynomial): a camera-frame
//! point `(x, y, z)` has `a = x / z`, `b = y / z`, `r = sqrt(a^2 + b^2)`, `theta = atan(r)`,
//! `theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)` and pixel
//! `u = fx (theta_d / r) a + cx`, `v = fy (theta_d / r) b + cy` (pixel-centre convention:
//! the adapter converts COLMAP's pixel-edge `cx, cy` by -0.5 first, as DUSt3R's
//! `colmap_to_opencv_intrinsics` does). The inverse solves `theta` by Newton's method.
//!
//! **Target pinhole K** ([`pinhole_for_fisheye`]): the focal length of OpenCV's
//! `fisheye::estimateNewCameraMatrixForUndistortRectify(K, D, (W, H), I, balance = 0)`
//! (the edge midpoints `(W/2, 0), (W, H/2), (W/2, H), (0, H/2)` (integer halves, as OpenCV)
//! are undistorted, and the largest of the four focal lengths that map them to the image
//! border is taken, i.e. the undistorted image is cropped to the inside of the fisheye
//! image), `fx = f`, `fy = f / (fx0 / fy0)`. The principal point is the image centre in the
//! pixel-centre convention, `((W - 1) / 2, (H - 1) / 2)`. DUSt3R and the official toolkit
//! force `(W / 2, H / 2)` instead (scannetpp issue #51), half a pixel off the centre in this
//! convention; any principal point is geometrically correct as long as the image is resampled
//! with the K that is delivered, which is what happens here. The output has the input's size.
//!
//! **Resampling** ([`UndistortMap`]): each output pixel centre `(u, v)` is unprojected with the
//! pinhole K, projected with the fisheye model to a source position `(sx, sy)`, and sampled
//! bilinearly in f64 (taps `floor`, `floor + 1`, weights from the fractional parts; OpenCV
//! quantises the position to 1/32 px, this does not). Positions outside
//! `[0, W-1] x [0, H-1]` give RGB 0 (OpenCV's `BORDER_CONSTANT`, as the official toolkit)
//! and mask 0. Masks (255 = valid, 0 = anonymised) are resampled bilinearly, rounded to the
//! nearest integer (OpenCV's `saturate_cast`), and every value below 255 becomes 0
//! (toolkit: "valid: 255, invalid: 0"), so a pixel is valid only when the anonymised taps
//! carry less than 1/510 of the weight.

use geloc_core::Intrinsics;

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

/// Errors of the undistortion set-up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UndistortError {
    /// Parameters that give no usable camera.
    #[error("fisheye camera: {0}")]
    BadCamera(String),
    /// Image buffers whose size does not match.
    #[error("buffer of {got} bytes, expected {expected} for the image size")]
    BufferSize {
        /// Bytes given.
        got: usize,
        /// Bytes expected.
        expected: usize,
    },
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
        let r = a.hypot(b);
        let s = if r < 1e-15 { 1.0 } else { self.theta_d(r.atan()) / r };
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
/// module documentation).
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

/// Per output pixel, the source position in the fisheye image (NaN when outside it).
#[derive(Debug, Clone)]
pub struct UndistortMap {
    /// Output (and source) width.
    pub width: usize,
    /// Output (and source) height.
    pub height: usize,
    /// `(sx, sy)` per output pixel, row-major.
    pub src: Vec<[f64; 2]>,
}

impl UndistortMap {
    /// The map from pinhole `k` (output) pixels to `cam` (source) pixels, both `width x height`.
    pub fn new(cam: &Fisheye, k: &Intrinsics, width: usize, height: usize) -> Self {
        let (wm, hm) = ((width as f64) - 1.0, (height as f64) - 1.0);
        let mut src = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let (a, b) = ((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy);
                let (sx, sy) = cam.project_normalized(a, b);
                let inside = (0.0..=wm).contains(&sx) && (0.0..=hm).contains(&sy);
                src.push(if inside { [sx, sy] } else { [f64::NAN; 2] });
            }
        }
        Self { width, height, src }
    }

    /// Bilinear taps and weights of output pixel `i`, `None` outside the source.
    fn taps(&self, i: usize) -> Option<[(usize, f64); 4]> {
        let [sx, sy] = *self.src.get(i)?;
        if sx.is_nan() || sy.is_nan() {
            return None;
        }
        let (x0, y0) = (sx.floor(), sy.floor());
        let (fx, fy) = (sx - x0, sy - y0);
        let (x0, y0) = (x0 as usize, y0 as usize);
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let w = self.width;
        Some([
            (y0 * w + x0, (1.0 - fx) * (1.0 - fy)),
            (y0 * w + x1, fx * (1.0 - fy)),
            (y1 * w + x0, (1.0 - fx) * fy),
            (y1 * w + x1, fx * fy),
        ])
    }

    /// Resamples an interleaved 8-bit image with `channels` channels.
    pub fn remap_u8(&self, src: &[u8], channels: usize) -> Result<Vec<u8>, UndistortError> {
        let expected = self.width * self.height * channels;
        if src.len() != expected {
            return Err(UndistortError::BufferSize { got: src.len(), expected });
        }
        let mut out = vec![0u8; expected];
        for (i, px) in out.chunks_exact_mut(channels).enumerate() {
            let Some(taps) = self.taps(i) else { continue };
            for (c, o) in px.iter_mut().enumerate() {
                let v: f64 =
                    taps.iter().map(|&(j, wt)| wt * f64::from(src[j * channels + c])).sum();
                *o = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        Ok(out)
    }

    /// Resamples an anonymisation mask: 255 where valid, 0 where any anonymised weight
    /// survives the rounding, and 0 outside the source image.
    pub fn remap_mask(&self, mask: &[u8]) -> Result<Vec<u8>, UndistortError> {
        let mut m = self.remap_u8(mask, 1)?;
        for (i, v) in m.iter_mut().enumerate() {
            if *v < 255 || self.taps(i).is_none() {
                *v = 0;
            }
        }
        Ok(m)
    }

    /// An all-valid mask pushed through the map (0 only outside the source image).
    pub fn coverage_mask(&self) -> Vec<u8> {
        (0..self.width * self.height)
            .map(|i| if self.taps(i).is_some() { 255 } else { 0 })
            .collect()
    }
}
