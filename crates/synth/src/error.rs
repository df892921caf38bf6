//! Errors of geloc-synth: invalid scene specifications and failures writing the neutral layout.

use std::path::PathBuf;

use geloc_core::CoreError;

/// An error generating, rendering or writing a synthetic scene.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A rig name that is not one of orbit, indoor, drive, scattered, walk, stereo.
    #[error("unknown rig {0:?} (expected one of: orbit, indoor, drive, scattered, walk, stereo)")]
    UnknownRig(String),
    /// A scene specification outside the supported ranges.
    #[error("invalid scene spec: {0}")]
    InvalidSpec(String),
    /// A frame index past the end of the scene.
    #[error("frame index {index} out of range (scene has {frames} frames)")]
    FrameOutOfRange {
        /// Requested index.
        index: usize,
        /// Number of frames in the scene.
        frames: usize,
    },
    /// A camera placement that does not define an orientation.
    #[error("degenerate camera placement: {0}")]
    DegenerateCamera(&'static str),
    /// A geometry value rejected by geloc-core.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// A file-system failure.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An image encoder failure (PNG or EXR).
    #[error("cannot encode {what}: {message}")]
    Encode {
        /// What was being encoded (e.g. "depth EXR of frame 3").
        what: String,
        /// The encoder's message.
        message: String,
    },
}
