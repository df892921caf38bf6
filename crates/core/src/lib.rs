//! `geloc-core`: the shared vocabulary of geloc. No I/O lives here.
//!
//! * [`camera`]: pinhole intrinsics in the OpenCV pixel-centre convention.
//! * [`transform`]: rigid transforms named by the frames they map between.
//! * [`depth`]: z-depth maps (f32, 0 = invalid).
//! * [`grid`]: the stride-8 grid definition.
//!
//! Conventions (everywhere after ingest): camera axes x right, y down, z forward;
//! poses are `world_from_cam` (X_world = R X_cam + t); the centre of the top-left
//! pixel is (0, 0).

pub mod camera;
pub mod depth;
pub mod error;
pub mod grid;
pub mod transform;

pub use camera::Intrinsics;
pub use depth::DepthMap;
pub use error::CoreError;
pub use transform::{Cam2FromCam1, CamFromWorld, Transform, WorldFromCam};
