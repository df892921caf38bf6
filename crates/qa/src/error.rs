//! Typed errors of the QA crate.

use std::path::PathBuf;

/// Everything that can go wrong in checking or reporting.
#[derive(Debug, thiserror::Error)]
pub enum QaError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML configuration is malformed or a value is out of range.
    #[error("QA config {what}: {detail}")]
    Config {
        /// File or field.
        what: String,
        /// What is wrong.
        detail: String,
    },
    /// A view handed to the checker is inconsistent (lengths, intrinsics).
    #[error("view {key}: {detail}")]
    BadView {
        /// View key.
        key: String,
        /// What is wrong.
        detail: String,
    },
    /// A parquet table could not be written or read.
    #[error("parquet {path}: {detail}")]
    Parquet {
        /// The table file.
        path: PathBuf,
        /// What went wrong.
        detail: String,
    },
    /// A view store, ingest log, pair table or epoch plan could not be read.
    #[error("{path}: {detail}")]
    Input {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// An error from the geometry crate.
    #[error("geometry: {0}")]
    Geometry(#[from] geloc_corr3d2d::Corr3d2dError),
    /// An error from the training-shard crate.
    #[error("training shards: {0}")]
    Train(#[from] geloc_train::TrainError),
    /// An error from geloc-synth.
    #[error("synthetic data: {0}")]
    Synth(#[from] geloc_synth::SynthError),
    /// An error from geloc-core.
    #[error("core: {0}")]
    Core(#[from] geloc_core::CoreError),
}
