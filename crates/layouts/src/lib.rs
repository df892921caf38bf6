//! `geloc-layouts`: writes synthetic scenes (from `geloc-synth`) in each dataset's native raw
//! release layout, with the real file names, encodings, units and camera conventions.
//!
//! These writers produce the fixtures that ingest's adapters are tested on, and the data of
//! `geloc demo`. By design they share no conversion code with the readers in `geloc-ingest`
//! (nor with `geloc_core::convert`): each writer implements the forward conversion from
//! geloc's convention to the dataset's own, from the dataset's documentation, so that a
//! misunderstanding of a format cannot hide in code shared by writer and reader.
//!
//! Every writer implements [`Layout`]; [`registry`] lists them sorted by name.

pub mod error;
pub mod layouts;

pub use error::LayoutError;

use std::path::Path;

/// What a layout writer is asked to produce.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayoutSpec {
    /// Number of scenes (sequences) to write.
    pub scenes: usize,
    /// Frames per scene (a writer may round to its rig's structure, e.g. camera count).
    pub frames: usize,
    /// Image width of the native release (the writer may choose its dataset's typical size
    /// when `None`).
    pub width: Option<usize>,
    /// Image height, as `width`.
    pub height: Option<usize>,
    /// Seed; scene k uses a seed derived from it deterministically.
    pub seed: u64,
}

/// Summary of what a writer wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WriteSummary {
    /// Scenes written.
    pub scenes: usize,
    /// Frames written (all scenes).
    pub frames: usize,
    /// Files written.
    pub files: usize,
}

/// A writer of one dataset's native layout.
pub trait Layout: Send + Sync {
    /// The dataset name, the same as the ingest adapter's (`"co3d"`, `"megadepth"`, ...).
    fn name(&self) -> &'static str;
    /// One line describing the layout written.
    fn description(&self) -> &'static str;
    /// Write `spec.scenes` synthetic scenes under `out` (created if missing).
    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError>;
}

/// Every built-in layout writer, sorted by name.
pub fn registry() -> Vec<Box<dyn Layout>> {
    let mut all = layouts::all();
    all.sort_by_key(|l| l.name());
    all
}

/// The layout writer of a dataset, if there is one.
pub fn get(name: &str) -> Option<Box<dyn Layout>> {
    registry().into_iter().find(|l| l.name() == name)
}
