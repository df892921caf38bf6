//! Errors of the layout writers.

use std::path::PathBuf;

/// A layout writer failure.
#[derive(Debug, thiserror::Error)]
pub enum LayoutError {
    /// Writing a file failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Rendering the synthetic scene failed.
    #[error("synthetic scene: {0}")]
    Synth(#[from] geloc_synth::SynthError),
    /// Encoding an image or container failed.
    #[error("encoding {what}: {detail}")]
    Encode {
        /// What was being encoded.
        what: &'static str,
        /// Why it failed.
        detail: String,
    },
    /// The spec cannot be written in this layout.
    #[error("invalid layout spec: {0}")]
    InvalidSpec(String),
}
