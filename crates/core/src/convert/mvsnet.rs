//! MVSNet / BlendedMVS `cams/{id:08}_cam.txt`:
//!
//! ```text
//! extrinsic
//! r11 r12 r13 t1      (4x4 world-to-camera, 4 lines)
//! ...
//!
//! intrinsic
//! fx 0 cx             (3x3 pixels, 3 lines)
//! ...
//!
//! DEPTH_MIN DEPTH_INTERVAL [DEPTH_NUM DEPTH_MAX]
//! ```
//!
//! The intrinsics are taken in the OpenCV pixel-centre convention, as DUSt3R's
//! `preprocess_blendedMVS.py` does; depth_min / depth_max may be <= 0 for a few cameras
//! (BlendedMVS README), so they are returned as written.

use nalgebra::Matrix3;

use crate::convert::extrinsics::{self, PoseDirection};
use crate::convert::parse_floats;
use crate::{CoreError, Intrinsics, WorldFromCam};

/// A parsed `cam.txt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MvsCam {
    /// Canonical camera-to-world pose (the inverse of the stored extrinsic).
    pub world_from_cam: WorldFromCam,
    /// Pixel intrinsics.
    pub intrinsics: Intrinsics,
    /// First number of the depth line.
    pub depth_min: f64,
    /// Second number of the depth line.
    pub depth_interval: f64,
    /// Third number, when present.
    pub depth_num: Option<f64>,
    /// Fourth number, when present.
    pub depth_max: Option<f64>,
}

const WHAT: &str = "MVSNet cam.txt";

/// Pose and intrinsics from already-parsed numbers: row-major 4x4 world-to-camera extrinsic
/// and row-major 3x3 intrinsic.
pub fn from_numbers(
    extrinsic: &[f64; 16],
    intrinsic: &[f64; 9],
) -> Result<(WorldFromCam, Intrinsics), CoreError> {
    let pose = extrinsics::world_from_cam_row_major_4x4(PoseDirection::WorldToCam, extrinsic)?;
    let k = Intrinsics::from_matrix(&Matrix3::from_row_slice(intrinsic))?;
    Ok((pose, k))
}

/// Parse the text of a `cam.txt` (pure; the caller reads the file).
pub fn parse_cam_txt(text: &str) -> Result<MvsCam, CoreError> {
    let lines: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    let section = |name: &str| {
        lines
            .iter()
            .position(|l| l.eq_ignore_ascii_case(name))
            .ok_or_else(|| CoreError::Parse { what: WHAT, detail: format!("no {name:?} line") })
    };
    let (e, i) = (section("extrinsic")?, section("intrinsic")?);
    let numbers = |from: usize, rows: usize, what: &str| -> Result<Vec<f64>, CoreError> {
        let expected = rows * rows; // 4x4 extrinsic, 3x3 intrinsic
        let block = lines.get(from + 1..from + 1 + rows).ok_or_else(|| CoreError::Parse {
            what: WHAT,
            detail: format!("{what} needs {rows} lines after its header"),
        })?;
        let v = parse_floats(&block.join(" "), WHAT)?;
        if v.len() != expected {
            return Err(CoreError::Parse {
                what: WHAT,
                detail: format!("{what} has {} numbers", v.len()),
            });
        }
        Ok(v)
    };
    let ext = numbers(e, 4, "extrinsic")?;
    let int = numbers(i, 3, "intrinsic")?;
    let depth_line = lines.get(i + 4).map_or(Ok(Vec::new()), |l| parse_floats(l, WHAT))?;
    let (ext, int): (&[f64; 16], &[f64; 9]) = match (ext[..].try_into(), int[..].try_into()) {
        (Ok(a), Ok(b)) => (a, b),
        _ => {
            return Err(CoreError::Parse {
                what: WHAT,
                detail: "extrinsic must be 4x4 and intrinsic 3x3".into(),
            })
        }
    };
    let (world_from_cam, intrinsics) = from_numbers(ext, int)?;
    let (depth_min, depth_interval) = match depth_line[..] {
        [a, b, ..] if depth_line.len() <= 4 => (a, b),
        _ => {
            return Err(CoreError::Parse {
                what: WHAT,
                detail: format!(
                    "depth line needs 2 to 4 numbers (DEPTH_MIN DEPTH_INTERVAL [NUM MAX]), got {}",
                    depth_line.len()
                ),
            })
        }
    };
    Ok(MvsCam {
        world_from_cam,
        intrinsics,
        depth_min,
        depth_interval,
        depth_num: depth_line.get(2).copied(),
        depth_max: depth_line.get(3).copied(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    const CAM: &str = "extrinsic\n\
        0.0 -1.0 0.0 1.0\n\
        1.0 0.0 0.0 2.0\n\
        0.0 0.0 1.0 3.0\n\
        0.0 0.0 0.0 1.0\n\
        \n\
        intrinsic\n\
        577.0 0.0 383.5\n\
        0.0 578.0 287.5\n\
        0.0 0.0 1.0\n\
        \n\
        425.0 2.5 192 905.0\n";

    #[test]
    fn hand_worked_cam_txt() {
        let c = parse_cam_txt(CAM).unwrap();
        // E = [Rz(90) | (1,2,3)] world-to-camera: camera centre -R^T t = (-2, 1, -3).
        assert!((c.world_from_cam.translation() - Vector3::new(-2.0, 1.0, -3.0)).norm() < 1e-12);
        let p = c.world_from_cam.inverse().apply(&Point3::new(1.0, 0.0, 0.0));
        assert!((p - Point3::new(1.0, 3.0, 3.0)).norm() < 1e-12);
        assert_eq!((c.intrinsics.fx, c.intrinsics.fy), (577.0, 578.0));
        assert_eq!((c.intrinsics.cx, c.intrinsics.cy), (383.5, 287.5));
        assert_eq!((c.depth_min, c.depth_interval), (425.0, 2.5));
        assert_eq!((c.depth_num, c.depth_max), (Some(192.0), Some(905.0)));
    }

    #[test]
    fn malformed_cam_txt() {
        assert!(parse_cam_txt("intrinsic\n1 0 0\n0 1 0\n0 0 1\n").is_err());
        assert!(parse_cam_txt(&CAM.replace("383.5", "abc")).is_err());
        assert!(parse_cam_txt(&CAM.replace("425.0 2.5 192 905.0", "425.0")).is_err());
        let short = CAM.replace("0.0 0.0 1.0 3.0\n", "");
        assert!(parse_cam_txt(&short).is_err());
    }
}
