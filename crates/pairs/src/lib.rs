//! `geloc-pairs`: which image pairs a training epoch uses.
//!
//! * [`plan`]: mixture specs (TOML and DUSt3R's string grammar, parsed without evaluation)
//!   and epoch plans, a pure function of (mixture, pair tables, seed, epoch).
//! * [`views`]: the per-scene view access mining needs ([`views::SceneViews`]).
//! * [`mine`]: covisibility mining inside a scene (depth-tested reprojection both ways,
//!   candidate pruning by camera neighbourhood and frustum overlap).
//! * [`table`]: pair tables as parquet, with a documented schema.
//! * [`import`]: DUSt3R-family pair files (npz / npy) resolved to view ids.

pub mod error;
pub mod import;
pub mod mine;
pub mod plan;
pub mod table;
pub mod views;

pub use error::PairsError;
