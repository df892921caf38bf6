//! `geloc-core`: the shared vocabulary of geloc. No I/O lives here.
//!
//! * [`camera`]: pinhole intrinsics in the OpenCV pixel-centre convention.
//! * [`transform`]: rigid transforms named by the frames they map between.
//! * [`depth`]: z-depth maps (f32, 0 = invalid).
//! * [`grid`]: the stride-8 grid definition.
//! * [`convert`]: converters from every upstream camera convention to the canonical one.
//! * [`resolution`]: DUSt3R's crop / rescale pipeline, the resolution buckets, grid-aligned
//!   crops between buckets, applied exactly to K, depth and RGB.
//! * [`metrics`]: relative-pose angular errors and AUC@5/10/20 (LoFTR / ReLoc3R).
//! * [`partition`]: the scene partition of `--partition i/N` (xxh3 of `dataset/scene`).
//! * [`simd`]: run-time dispatch of hot loops to an AVX2 + FMA build (same results).
//!
//! Conventions (everywhere after ingest): camera axes x right, y down, z forward;
//! poses are `world_from_cam` (X_world = R X_cam + t); the centre of the top-left
//! pixel is (0, 0).

pub mod camera;
pub mod convert;
pub mod depth;
pub mod error;
pub mod grid;
pub mod metrics;
pub mod partition;
pub mod resolution;
pub mod simd;
pub mod transform;

pub use camera::Intrinsics;
pub use depth::DepthMap;
pub use error::CoreError;
pub use partition::Partition;
pub use resolution::Bucket;
pub use transform::{Cam1FromCam2, Cam2FromCam1, CamFromWorld, Transform, WorldFromCam};
