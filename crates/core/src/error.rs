//! Errors of geloc-core: invalid geometry or values handed in by a caller.

/// An invalid value given to a geloc-core constructor or converter.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum CoreError {
    /// Intrinsics that are not finite or have non-positive focal lengths.
    #[error("invalid intrinsics: {0}")]
    InvalidIntrinsics(String),
    /// A rotation that is not orthonormal with determinant +1 (within tolerance).
    #[error("invalid rotation: {0}")]
    InvalidRotation(String),
    /// A value that is not finite where a finite one is required.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// Buffer length does not match the declared dimensions.
    #[error("size mismatch: expected {expected} values for {what}, got {got}")]
    SizeMismatch {
        /// What was being built.
        what: &'static str,
        /// Expected number of elements.
        expected: usize,
        /// Actual number of elements.
        got: usize,
    },
    /// A geometric operation that cannot be carried out (e.g. a crop outside the image).
    #[error("invalid geometry: {0}")]
    InvalidGeometry(String),
    /// Text handed to a pure parser (e.g. one line of a trajectory file) is malformed.
    #[error("cannot parse {what}: {detail}")]
    Parse {
        /// What was being parsed (e.g. "ARKitScenes .traj line").
        what: &'static str,
        /// What is wrong, naming the field.
        detail: String,
    },
}
