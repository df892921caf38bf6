//! `geloc-train`: training shards for GeLoc3R (layout and record schema in
//! docs/TRAINING_SHARDS.md), their builder behind `geloc build`, and the Rust reader.
//!
//! * [`layout`]: the canonical stored image of a view and the exact crop rule per bucket,
//!   [`CoverPolicy`] for views whose aspect ratio does not match a bucket.
//! * [`schema`]: the record schema on the geloc-shard container; [`jpeg`]: the canonical
//!   images' JPEG codec ([`JpegSettings`]: quality and chroma subsampling).
//! * [`source`]: what the builder reads ([`ViewSource`], [`PairSource`]); [`store_source`]:
//!   the geloc-ingest view stores as a [`ViewSource`]; [`pair_table`]: parquet pair tables as a
//!   [`PairSource`];
//!   [`synthetic`]: implementations over `geloc-synth` scenes.
//! * [`build`](mod@build): the builder ([`build()`], [`BuildOptions`]).
//! * [`merge`]: combining the shard sets of `geloc build --partition i/N` runs
//!   ([`merge::merge_sets`]), byte-identical to a single build.
//! * [`reader`]: [`TrainSet`] (views and pairs at a bucket); [`batch`]: [`PairBatch`] and
//!   [`TrainSet::read_pairs`]; [`corr`]: ground-truth correspondences on the stride-8 grids.
//!
//! Conventions: OpenCV camera axes, pixel-centre K, `world_from_cam` poses; grid point (r, c)
//! of a delivered image is pixel (8c + 4, 8r + 4); relative poses are named
//! `cam2_from_cam1` (maps camera-1 points into camera 2) and `cam1_from_cam2`.

pub mod batch;
pub mod build;
pub mod corr;
pub mod error;
pub mod imgnorm;
pub mod jpeg;
pub mod layout;
pub mod merge;
pub mod pair_table;
pub mod reader;
pub mod schema;
pub mod source;
pub mod store_source;
pub mod synthetic;

pub use batch::PairBatch;
pub use build::{build, partition_of, BuildOptions, BuildSummary};
pub use corr::{correspondences, Correspondences, Grid};
pub use error::TrainError;
pub use jpeg::{JpegSettings, Subsampling};
pub use layout::{CoverPolicy, SHORT_SIDES};
pub use reader::{PairSample, TrainSet, ViewInfo, ViewSample};
pub use schema::{train_schema, PointsDType, ViewMeta, SCHEMA_NAME};
pub use source::{PairEntry, PairSource, SourceView, ViewSource};
