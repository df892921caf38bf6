//! Exact K and pose after rotating an image by a multiple of 90 degrees (ARKitScenes "sky
//! direction" fix-up, datasets.md §3.2 / §3.5).
//!
//! Rotating the raster renames the camera axes; the camera centre does not move. For a
//! `W x H` image (pixel-centre convention):
//!
//! | rotation | pixel (u, v) goes to | new K (fx, fy, cx, cy) | new camera axes |
//! |---|---|---|---|
//! | 90 deg CCW (PIL `ROTATE_90`) | (v, W-1-u) | (fy, fx, cy, W-1-cx) | X' = Y, Y' = -X |
//! | 90 deg CW (PIL `ROTATE_270`) | (H-1-v, u) | (fy, fx, H-1-cy, cx) | X' = -Y, Y' = X |
//! | 180 deg | (W-1-u, H-1-v) | (fx, fy, W-1-cx, H-1-cy) | X' = -X, Y' = -Y |
//!
//! DUSt3R's `preprocess_arkitscenes.py` keeps `cx`, `cy` where the exact values are
//! `W-1-cx` / `H-1-cy` (an error of |W-1-2cx| px); this module is exact.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};

use crate::transform::Cam;
use crate::{CoreError, DepthMap, Intrinsics, Transform, WorldFromCam};

/// A rotation of the image raster.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageRotation {
    /// No rotation.
    None,
    /// 90 degrees counter-clockwise (PIL `Image.ROTATE_90`, cv2 `ROTATE_90_COUNTERCLOCKWISE`).
    Ccw90,
    /// 90 degrees clockwise (PIL `Image.ROTATE_270`, cv2 `ROTATE_90_CLOCKWISE`).
    Cw90,
    /// 180 degrees.
    Half,
}

impl ImageRotation {
    /// Size (width, height) of the rotated image.
    pub fn rotated_size(self, width: usize, height: usize) -> (usize, usize) {
        match self {
            Self::None | Self::Half => (width, height),
            Self::Ccw90 | Self::Cw90 => (height, width),
        }
    }

    /// Where pixel-centre coordinate (u, v) of the `width x height` source lands.
    pub fn map_pixel(self, u: f64, v: f64, width: usize, height: usize) -> (f64, f64) {
        let (w1, h1) = (width as f64 - 1.0, height as f64 - 1.0);
        match self {
            Self::None => (u, v),
            Self::Ccw90 => (v, w1 - u),
            Self::Cw90 => (h1 - v, u),
            Self::Half => (w1 - u, h1 - v),
        }
    }

    /// K of the rotated image.
    pub fn intrinsics(self, k: &Intrinsics, width: usize, height: usize) -> Intrinsics {
        let (w1, h1) = (width as f64 - 1.0, height as f64 - 1.0);
        let (fx, fy, cx, cy) = (k.fx, k.fy, k.cx, k.cy);
        let (fx, fy, cx, cy) = match self {
            Self::None => (fx, fy, cx, cy),
            Self::Ccw90 => (fy, fx, cy, w1 - cx),
            Self::Cw90 => (fy, fx, h1 - cy, cx),
            Self::Half => (fx, fy, w1 - cx, h1 - cy),
        };
        Intrinsics { fx, fy, cx, cy }
    }

    /// The axis change `X_rotated = M X_cam`.
    pub fn rotated_from_cam(self) -> Matrix3<f64> {
        match self {
            Self::None => Matrix3::identity(),
            Self::Ccw90 => Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            Self::Cw90 => Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            Self::Half => Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0),
        }
    }

    /// The camera-to-world pose of the rotated camera: `world_from_cam * inv(M)`.
    pub fn world_from_cam(self, pose: &WorldFromCam) -> WorldFromCam {
        let m = Rotation3::from_matrix_unchecked(self.rotated_from_cam().transpose());
        let cam_from_rot: Transform<Cam, Cam> = Transform::from_isometry(Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_rotation_matrix(&m),
        ));
        *pose * cam_from_rot
    }

    /// Rotate a row-major `width x height` raster of `C`-sample pixels.
    pub fn rotate_raster<T: Copy, const C: usize>(
        self,
        data: &[T],
        width: usize,
        height: usize,
    ) -> Result<Vec<T>, CoreError> {
        let n = width.checked_mul(height).and_then(|n| n.checked_mul(C));
        if n != Some(data.len()) {
            return Err(CoreError::SizeMismatch {
                what: "raster to rotate",
                expected: n.unwrap_or(usize::MAX),
                got: data.len(),
            });
        }
        // Output pixels in output order, each read from its source pixel: source (u, v) goes
        // to (v, width-1-u) for Ccw90, (height-1-v, u) for Cw90, (width-1-u, height-1-v)
        // for Half.
        let px = |i: usize| -> [T; C] {
            let p = &data[i * C..i * C + C];
            std::array::from_fn(|k| p[k])
        };
        let (nw, nh) = self.rotated_size(width, height);
        let n = width * height;
        let mut out: Vec<[T; C]> = Vec::with_capacity(n);
        match self {
            Self::None => return Ok(data.to_vec()),
            // Pixel index v*width+u goes to (height-1-v)*width + (width-1-u): the reverse.
            Self::Half => out.extend((0..n).rev().map(px)),
            Self::Ccw90 => {
                for y in 0..nh {
                    let u = width - 1 - y;
                    out.extend((0..nw).map(|v| px(v * width + u)));
                }
            }
            Self::Cw90 => {
                for u in 0..nh {
                    out.extend((0..nw).map(|x| px((height - 1 - x) * width + u)));
                }
            }
        }
        Ok(out.into_flattened())
    }

    /// Rotate a depth map (values unchanged: z-depth is the same along the same optical axis).
    pub fn rotate_depth(self, depth: &DepthMap) -> Result<DepthMap, CoreError> {
        let (w, h) = (depth.width(), depth.height());
        let data = self.rotate_raster::<f32, 1>(depth.data(), w, h)?;
        let (nw, nh) = self.rotated_size(w, h);
        Ok(DepthMap::from_clean(nw, nh, data))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    /// The rotation pixel by pixel (the mapping rule written out).
    fn rotate_plain<T: Copy, const C: usize>(
        r: ImageRotation,
        data: &[T],
        width: usize,
        height: usize,
    ) -> Vec<T> {
        let (nw, _) = r.rotated_size(width, height);
        let mut out = data.to_vec();
        for v in 0..height {
            for u in 0..width {
                let (x, y) = match r {
                    ImageRotation::None => (u, v),
                    ImageRotation::Ccw90 => (v, width - 1 - u),
                    ImageRotation::Cw90 => (height - 1 - v, u),
                    ImageRotation::Half => (width - 1 - u, height - 1 - v),
                };
                let (src, dst) = ((v * width + u) * C, (y * nw + x) * C);
                out[dst..dst + C].copy_from_slice(&data[src..src + C]);
            }
        }
        out
    }

    #[test]
    fn rasters_rotate_as_the_pixel_rule() {
        for (w, h) in [(5, 3), (1, 4), (4, 1), (7, 7), (1, 1)] {
            let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
            let z: Vec<f32> = (0..w * h).map(|i| i as f32 * 0.5).collect();
            for r in [
                ImageRotation::None,
                ImageRotation::Ccw90,
                ImageRotation::Cw90,
                ImageRotation::Half,
            ] {
                let got = r.rotate_raster::<u8, 3>(&rgb, w, h).unwrap();
                assert_eq!(got, rotate_plain::<u8, 3>(r, &rgb, w, h), "{r:?} {w}x{h}");
                let got = r.rotate_raster::<f32, 1>(&z, w, h).unwrap();
                assert_eq!(got, rotate_plain::<f32, 1>(r, &z, w, h), "{r:?} {w}x{h}");
            }
        }
        assert!(ImageRotation::Cw90.rotate_raster::<u8, 3>(&[0; 5], 1, 2).is_err());
    }

    #[test]
    fn projections_follow_the_raster() {
        // 640x480, K = (500, 510, 300.25, 250.75), camera at (1, 2, 3) looking along +z.
        let k = Intrinsics::new(500.0, 510.0, 300.25, 250.75).unwrap();
        let pose =
            WorldFromCam::from_rt(&Matrix3::identity(), &Vector3::new(1.0, 2.0, 3.0)).unwrap();
        let x = Point3::new(1.4, 1.7, 7.0);
        let uv = k.project(&pose.inverse().apply(&x)).unwrap();
        for r in
            [ImageRotation::None, ImageRotation::Ccw90, ImageRotation::Cw90, ImageRotation::Half]
        {
            let (eu, ev) = r.map_pixel(uv.x, uv.y, 640, 480);
            let k2 = r.intrinsics(&k, 640, 480);
            let p2 = r.world_from_cam(&pose);
            let got = k2.project(&p2.inverse().apply(&x)).unwrap();
            assert!((got.x - eu).abs() < 1e-9 && (got.y - ev).abs() < 1e-9, "{r:?}");
            assert!((p2.translation() - pose.translation()).norm() < 1e-15);
        }
        // CCW: the exact cy is W-1-cx = 639 - 300.25 = 338.75 (DUSt3R would keep 300.25).
        let k2 = ImageRotation::Ccw90.intrinsics(&k, 640, 480);
        assert_eq!((k2.fx, k2.fy, k2.cx, k2.cy), (510.0, 500.0, 250.75, 338.75));
    }

    #[test]
    fn raster_rotation_hand_example() {
        // 3x2 image  a b c      CCW 90 ->  c f     CW 90 -> d a     180 -> f e d
        //            d e f                 b e              e b            c b a
        //                                  a d              f c
        let img = [1u8, 2, 3, 4, 5, 6];
        let ccw = ImageRotation::Ccw90.rotate_raster::<u8, 1>(&img, 3, 2).unwrap();
        assert_eq!(ccw, [3, 6, 2, 5, 1, 4]);
        let cw = ImageRotation::Cw90.rotate_raster::<u8, 1>(&img, 3, 2).unwrap();
        assert_eq!(cw, [4, 1, 5, 2, 6, 3]);
        let half = ImageRotation::Half.rotate_raster::<u8, 1>(&img, 3, 2).unwrap();
        assert_eq!(half, [6, 5, 4, 3, 2, 1]);
        assert!(ImageRotation::Half.rotate_raster::<u8, 3>(&img, 3, 2).is_err());
        let (d, _) = DepthMap::from_f32(3, 2, img.iter().map(|&v| f32::from(v)).collect()).unwrap();
        let r = ImageRotation::Ccw90.rotate_depth(&d).unwrap();
        assert_eq!((r.width(), r.height(), r.get(0, 0)), (2, 3, Some(3.0)));
    }
}
