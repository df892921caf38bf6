//! `geloc-qa`: data quality assurance for GeLoc3R training data.
//!
//! * [`view`]: the checker's view of a training view (stride-8 camera-frame points, K, pose).
//! * [`config`]: thresholds, the perturbation protocol and the gates (TOML, documented
//!   defaults).
//! * [`check`]: the per-pair checker (overlap, GCR applicability, depth consistency, flags).
//! * [`recover`]: pose recovery from ground-truth correspondences under the perturbation
//!   protocol (weighted RANSAC, paper and robust modes).
//! * [`table`]: the checker's results as parquet (schema in `docs/QA.md`).
//! * [`synthetic`]: checker inputs from `geloc-synth` scenes, and fault injection for tests.
//! * [`shards`]: the checker over a training-shard set: pair lists, pair-table rows (and the
//!   `table_mismatch` rules), consecutive views.
//! * [`stats`]: view-store / ingest-log, pair-table and epoch-plan statistics for the report.
//! * [`report`]: the offline HTML report with inline SVG plots, and its parquet tables.
//!
//! Conventions: poses are `world_from_cam` (OpenCV axes); the relative pose of a pair
//! (view a = 1, view b = 2) is `cam2_from_cam1 = inv(world_from_cam_b) * world_from_cam_a`.

#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod check;
pub mod config;
pub mod error;
pub mod inputs;
pub mod recover;
pub mod report;
pub mod shards;
pub mod stats;
pub mod svg;
pub mod synthetic;
pub mod table;
pub mod tables;
pub mod view;

pub use check::{check_pair, check_pairs, Flag, PairCheck};
pub use config::{Gates, Perturbation, QaConfig, Thresholds};
pub use error::QaError;
pub use view::GridView;
