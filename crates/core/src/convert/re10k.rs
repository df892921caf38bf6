//! RealEstate10K camera files: after the URL line, one line per frame with 19 numbers
//! `timestamp_us fx fy cx cy k1 k2 p00 p01 ... p23`.
//!
//! * Intrinsics are normalised by the image size: `fx/W, fy/H, cx/W, cy/H` with the origin
//!   at the top-left image *corner* (cx = cy = 0.5 is the image centre; pixelSplat builds its
//!   rays at pixel centres `(i + 0.5)/W` in the same normalised frame). In OpenCV pixel-centre
//!   pixels: `fx W, fy H, cx W - 0.5, cy H - 0.5`.
//! * `k1 k2` are zero in the release (carried, not applied).
//! * The 12 numbers are a row-major 3x4 **world-to-camera** `[R | t]`, OpenCV axes.

use crate::convert::extrinsics::{self, PoseDirection};
use crate::convert::parse_floats;
use crate::{CoreError, Intrinsics, WorldFromCam};

/// One parsed RealEstate10K frame line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Re10kFrame {
    /// Timestamp in microseconds (frame time in the YouTube video).
    pub timestamp_us: u64,
    /// Normalised `[fx/W, fy/H, cx/W, cy/H]`.
    pub intrinsics: [f64; 4],
    /// The two distortion numbers as written (zero in the release).
    pub distortion: [f64; 2],
    /// Row-major 3x4 world-to-camera `[R | t]`.
    pub w2c: [f64; 12],
}

const WHAT: &str = "RealEstate10K camera line";

/// Parse one frame line (not the URL line).
pub fn parse_line(line: &str) -> Result<Re10kFrame, CoreError> {
    let mut tokens = line.split_whitespace();
    let ts_tok = tokens
        .next()
        .ok_or_else(|| CoreError::Parse { what: WHAT, detail: "empty line".into() })?;
    let timestamp_us = ts_tok.parse::<u64>().map_err(|_| CoreError::Parse {
        what: WHAT,
        detail: format!("timestamp {ts_tok:?} is not an unsigned integer"),
    })?;
    let rest = parse_floats(&tokens.collect::<Vec<_>>().join(" "), WHAT)?;
    if rest.len() != 18 {
        return Err(CoreError::Parse {
            what: WHAT,
            detail: format!("expected 19 numbers, got {}", rest.len() + 1),
        });
    }
    let mut w2c = [0.0; 12];
    w2c.copy_from_slice(&rest[6..]);
    Ok(Re10kFrame {
        timestamp_us,
        intrinsics: [rest[0], rest[1], rest[2], rest[3]],
        distortion: [rest[4], rest[5]],
        w2c,
    })
}

/// OpenCV pixel-centre intrinsics of normalised ones for a `width x height` frame.
pub fn intrinsics(
    normalised: [f64; 4],
    width: usize,
    height: usize,
) -> Result<Intrinsics, CoreError> {
    let (w, h) = (width as f64, height as f64);
    let [fx, fy, cx, cy] = normalised;
    Intrinsics::new(fx * w, fy * h, cx * w - 0.5, cy * h - 0.5)
}

/// The inverse of [`intrinsics`].
pub fn normalised_intrinsics(k: &Intrinsics, width: usize, height: usize) -> [f64; 4] {
    let (w, h) = (width as f64, height as f64);
    [k.fx / w, k.fy / h, (k.cx + 0.5) / w, (k.cy + 0.5) / h]
}

impl Re10kFrame {
    /// The canonical camera-to-world pose.
    pub fn world_from_cam(&self) -> Result<WorldFromCam, CoreError> {
        extrinsics::world_from_cam_row_major_3x4(PoseDirection::WorldToCam, &self.w2c)
    }

    /// Pixel intrinsics for the frame size the images were extracted at.
    pub fn intrinsics(&self, width: usize, height: usize) -> Result<Intrinsics, CoreError> {
        intrinsics(self.intrinsics, width, height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Point3, Vector3};

    // Frame 1 of RealEstate10K clip 0c11dbe781b1c11c (shared/data/real/realestate10k,
    // from hehao13/CameraCtrl assets/pose_files).
    const LINE: &str = "89889800 0.485388169 0.862912326 0.500000000 0.500000000 0.000000000 \
        0.000000000 0.959632158 -0.051068146 0.276583046 0.339363991 0.046715312 0.998659134 \
        0.022308502 0.111317310 -0.277351439 -0.008487292 0.960731030 -0.353512177";

    #[test]
    fn real_line() {
        let f = parse_line(LINE).unwrap();
        assert_eq!(f.timestamp_us, 89_889_800);
        // For 640x360 frames: fx = 0.485388169*640 = 310.64843, fy = 0.862912326*360 =
        // 310.64844 (square pixels, as expected of a video frame); centre (319.5, 179.5).
        let k = f.intrinsics(640, 360).unwrap();
        assert!((k.fx - 310.648_428_16).abs() < 1e-6 && (k.fy - 310.648_437_36).abs() < 1e-6);
        assert_eq!((k.cx, k.cy), (319.5, 179.5));
        let pose = f.world_from_cam().unwrap();
        let r = Matrix3::from_row_slice(&[
            0.959632158,
            -0.051068146,
            0.276583046,
            0.046715312,
            0.998659134,
            0.022308502,
            -0.277351439,
            -0.008487292,
            0.960731030,
        ]);
        let t = Vector3::new(0.339363991, 0.111317310, -0.353512177);
        // The camera centre -R^T t maps to the camera origin under the stored w2c.
        let c = Point3::from(-(r.transpose() * t));
        assert!((pose.translation() - c.coords).norm() < 1e-6);
        assert!((r * c.coords + t).norm() < 1e-6);
        assert!(parse_line("89889800 0.5 0.5").is_err());
        assert!(parse_line("-5 0 0 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1 0").is_err());
    }

    #[test]
    fn normalised_round_trip() {
        let k = intrinsics([0.5, 0.9, 0.5, 0.5], 640, 360).unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (320.0, 324.0, 319.5, 179.5));
        assert_eq!(normalised_intrinsics(&k, 640, 360), [0.5, 0.9, 0.5, 0.5]);
    }
}
