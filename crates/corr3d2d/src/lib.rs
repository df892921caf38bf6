//! `geloc-corr3d2d`: the geometry behind GeLoc3R's supervision.
//!
//! * [`unproject`]: stride-8 unprojection of a depth map into camera-frame points.
//! * [`correspond`]: 3D-2D correspondences for any relative pose, depth test, overlap ratios.
//! * [`pnp`]: PnP solvers in f64 (EPnP with a planar case, P3P Lambda Twist, a planar-safe
//!   solver, Levenberg-Marquardt refinement).
//! * [`ransac`]: weighted RANSAC (`paper` = algorithm 1 exactly, `robust` = the default).
//! * [`batch`]: many problems in parallel with rayon, deterministic per-problem seeds.
//! * [`pnpb`]: a bounded, validated reader of the PNPB v1 benchmark format.
//!
//! Convention: `X2 = R X1 + t` (a [`geloc_core::Cam2FromCam1`]), pixels in the pixel-centre
//! convention of `geloc_core::Intrinsics`.

// `!(x > 0.0)` is used on purpose throughout: it also rejects NaN, which `x <= 0.0` would not.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod batch;
pub mod correspond;
pub mod error;
pub mod pose;
pub mod unproject;

pub use correspond::{
    gt_correspondences, overlap, project_to_view2, DepthTestConfig, Overlap, Projections, View,
};
pub use error::{Corr3d2dError, PnpbError};
pub use pose::Pose;
pub use unproject::{unproject_grid, GridPoints, UnprojectConfig};
pub mod pnp;
pub mod pnpb;
pub mod ransac;
pub use batch::{problem_seed, solve_batch, solve_batch_timed, with_threads, Timed};
pub use pnpb::{parse_pnpb, write_pnpb, PnpbProblem};
pub use ransac::{
    solve, Mode, NotApplicable, PnpInput, PnpOutcome, PnpSolution, RansacConfig, StopReason,
};
