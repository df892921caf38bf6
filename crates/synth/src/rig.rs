//! Camera rigs shaped like the training datasets, and camera-placement helpers.
//!
//! A [`Rig`] names a scene family and the way cameras move through it (see each variant).
//! The per-rig scene content and camera paths are built in [`crate::worlds`]; this module owns
//! the enum, its names, and the helpers that turn "eye, target, field of view" into an OpenCV
//! `world_from_cam` and pixel-centre intrinsics. World frames are z-up, metres.

use std::fmt;
use std::str::FromStr;

use geloc_core::{Intrinsics, WorldFromCam};
use nalgebra::{Matrix3, Point3, Vector3};

use crate::SynthError;

/// A camera rig / scene family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Rig {
    /// Object-centric orbit around objects on a ground plane (CO3D, WildRGB-D).
    Orbit,
    /// Hand-held walk inside a furnished room (ScanNet++, ARKitScenes); has depth holes.
    Indoor,
    /// A car driving down a street with five cameras: front, front-left, front-right,
    /// side-left, side-right (Waymo). Frame `i` is camera `i % 5` at time step `i / 5`.
    Drive,
    /// Independent, widely scattered views of a landmark with varying intrinsics
    /// (Habitat, BlendedMVS, MegaDepth).
    Scattered,
    /// Forward walk-through of a hallway (RealEstate10K). That dataset ships no depth, so a
    /// higher layer flags it `has_depth = false` ([`Rig::dataset_has_depth`]); synth still
    /// renders exact depth.
    Walk,
    /// Rectified stereo pairs with a fixed baseline among floating objects (StaticThings3D).
    /// Frames `2k` (left) and `2k + 1` (right) form a pair; the frame count must be even.
    Stereo,
}

/// Stereo baseline of [`Rig::Stereo`], metres (right camera = left + baseline along cam x).
pub const STEREO_BASELINE: f64 = 0.3;

/// The camera names of [`Rig::Drive`], in frame order (frame `i` uses `DRIVE_CAMERAS[i % 5]`).
pub const DRIVE_CAMERAS: [&str; 5] =
    ["front", "front_left", "front_right", "side_left", "side_right"];

impl Rig {
    /// All rigs, in CLI order.
    pub const ALL: [Rig; 6] =
        [Rig::Orbit, Rig::Indoor, Rig::Drive, Rig::Scattered, Rig::Walk, Rig::Stereo];

    /// The lowercase name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Rig::Orbit => "orbit",
            Rig::Indoor => "indoor",
            Rig::Drive => "drive",
            Rig::Scattered => "scattered",
            Rig::Walk => "walk",
            Rig::Stereo => "stereo",
        }
    }

    /// The datasets whose capture this rig imitates.
    pub fn imitates(self) -> &'static str {
        match self {
            Rig::Orbit => "CO3Dv2, WildRGB-D",
            Rig::Indoor => "ScanNet++, ARKitScenes",
            Rig::Drive => "Waymo Open",
            Rig::Scattered => "Habitat, BlendedMVS, MegaDepth",
            Rig::Walk => "RealEstate10K",
            Rig::Stereo => "StaticThings3D",
        }
    }

    /// Whether the imitated dataset ships depth (false for [`Rig::Walk`]). Synth always
    /// renders depth; this flag is for the layers that mimic the dataset.
    pub fn dataset_has_depth(self) -> bool {
        self != Rig::Walk
    }
}

impl fmt::Display for Rig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Rig {
    type Err = SynthError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Rig::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| SynthError::UnknownRig(s.to_string()))
    }
}

/// Pixel-centre intrinsics with square pixels, horizontal field of view `hfov` (radians) and
/// the principal point at the image centre shifted by (`dx`, `dy`) pixels.
pub fn intrinsics_from_hfov(
    width: usize,
    height: usize,
    hfov: f64,
    dx: f64,
    dy: f64,
) -> Intrinsics {
    let f = (width as f64 / 2.0) / (hfov / 2.0).tan();
    Intrinsics {
        fx: f,
        fy: f,
        cx: (width as f64 - 1.0) / 2.0 + dx,
        cy: (height as f64 - 1.0) / 2.0 + dy,
    }
}

/// OpenCV `world_from_cam` for a camera at `eye` looking at `target`, world up `up`
/// (x right, y down, z forward), then rolled by `roll` radians about the optical axis.
/// Errors when the view direction is (nearly) parallel to `up` or eye == target.
pub fn look_at(
    eye: &Point3<f64>,
    target: &Point3<f64>,
    up: &Vector3<f64>,
    roll: f64,
) -> Result<WorldFromCam, SynthError> {
    let fwd = target - eye;
    let z = fwd.try_normalize(1e-9).ok_or(SynthError::DegenerateCamera("eye equals target"))?;
    let x = z
        .cross(up)
        .try_normalize(1e-6)
        .ok_or(SynthError::DegenerateCamera("view direction parallel to up"))?;
    let y = z.cross(&x);
    let (s, c) = roll.sin_cos();
    let (xr, yr) = (x * c + y * s, y * c - x * s);
    let r = Matrix3::from_columns(&[xr, yr, z]);
    WorldFromCam::from_rt(&r, &eye.coords).map_err(SynthError::Core)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_axes_are_opencv() {
        // Looking along world +x with z up: cam x = world -y (right), cam y = world -z (down).
        let w =
            look_at(&Point3::origin(), &Point3::new(5.0, 0.0, 0.0), &Vector3::z(), 0.0).unwrap();
        let r = w.rotation();
        assert!((r.column(0) - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((r.column(1) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!((r.column(2) - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(
            look_at(&Point3::origin(), &Point3::new(0.0, 0.0, 1.0), &Vector3::z(), 0.0).is_err()
        );
    }

    #[test]
    fn names_round_trip() {
        for r in Rig::ALL {
            assert_eq!(r.name().parse::<Rig>().unwrap(), r);
        }
        assert!("orbitt".parse::<Rig>().is_err());
    }

    #[test]
    fn hfov_intrinsics() {
        let k = intrinsics_from_hfov(640, 480, std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        assert!((k.fx - 320.0).abs() < 1e-9);
        assert_eq!((k.cx, k.cy), (319.5, 239.5));
    }
}
