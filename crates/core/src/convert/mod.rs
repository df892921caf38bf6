//! Converters from every upstream camera convention listed in datasets.md to the canonical one
//! (OpenCV axes x right / y down / z forward, `world_from_cam`, pixel-centre intrinsics).
//!
//! One file per convention family; each converter has an inverse so that round trips can be
//! tested. Everything here is pure: numbers (or one line / one small text) in, typed values
//! out. Reading files is the job of ingest.
//!
//! | module | upstream convention |
//! |---|---|
//! | [`extrinsics`] | world-to-camera vs camera-to-world 3x4 / 4x4 matrices |
//! | [`axes`] | camera axes: OpenGL / Habitat, PyTorch3D, Waymo, OpenCV |
//! | [`pytorch3d`] | CO3D: PyTorch3D row-vector R, T and NDC intrinsics (both formats) |
//! | [`colmap`] | COLMAP qvec (w, x, y, z) / tvec and the pixel-edge principal point |
//! | [`waymo`] | Waymo camera-to-vehicle, vehicle-to-global and intrinsic vector |
//! | [`trajectory`] | ARKitScenes `.traj` axis-angle lines and pose interpolation |
//! | [`re10k`] | RealEstate10K camera lines (normalised intrinsics, 3x4 world-to-camera) |
//! | [`mvsnet`] | MVSNet / BlendedMVS `cam.txt` |
//! | [`rotate`] | exact K and pose after 90 / 180 degree image rotations (ARKitScenes) |

pub mod axes;
pub mod colmap;
pub mod extrinsics;
pub mod mvsnet;
pub mod pytorch3d;
pub mod re10k;
pub mod rotate;
pub mod trajectory;
pub mod waymo;

use crate::CoreError;

/// Parse whitespace-separated floats, naming `what` and the token position on error.
pub(crate) fn parse_floats(text: &str, what: &'static str) -> Result<Vec<f64>, CoreError> {
    text.split_whitespace()
        .enumerate()
        .map(|(i, tok)| {
            let v: f64 = tok.parse().map_err(|_| CoreError::Parse {
                what,
                detail: format!("token {i} {tok:?} is not a number"),
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(CoreError::Parse { what, detail: format!("token {i} {tok:?} is not finite") })
            }
        })
        .collect()
}
