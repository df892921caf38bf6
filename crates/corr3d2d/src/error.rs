//! Errors of geloc-corr3d2d: invalid inputs handed in by a caller, and malformed PNPB files.

/// An invalid input to a geloc-corr3d2d function.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum Corr3d2dError {
    /// Two inputs that must have the same length do not.
    #[error("length mismatch: {what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// What was checked (e.g. "pixels vs points").
        what: &'static str,
        /// Expected number of entries.
        expected: usize,
        /// Actual number of entries.
        got: usize,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// Which input holds the value.
        what: &'static str,
        /// Index of the first offending entry.
        index: usize,
    },
    /// A weight that is negative.
    #[error("negative weight {value} at index {index}")]
    NegativeWeight {
        /// Index of the first negative weight.
        index: usize,
        /// The weight.
        value: f64,
    },
    /// Weights that do not sum to 1 within the configured tolerance.
    #[error("weights must sum to 1 (tolerance {tolerance:e}), they sum to {sum}")]
    WeightsNotNormalised {
        /// The sum of the weights.
        sum: f64,
        /// The allowed deviation from 1.
        tolerance: f64,
    },
    /// Fewer points than the minimal solver needs (with positive weight, where that matters).
    #[error("too few points: {got} given, at least {needed} needed ({what})")]
    TooFewPoints {
        /// What was counted.
        what: &'static str,
        /// Points available.
        got: usize,
        /// Points needed.
        needed: usize,
    },
    /// The 3D points are coincident or collinear: no pose is determined.
    #[error("degenerate 3D points: {0}")]
    DegeneratePoints(String),
    /// Intrinsics that are not finite or have non-positive focal lengths.
    #[error("invalid intrinsics: {0}")]
    InvalidIntrinsics(String),
    /// A prior pose that is not finite or not a rotation.
    #[error("invalid prior pose: {0}")]
    InvalidPrior(String),
    /// A configuration value that is out of range.
    #[error("invalid config: {field} = {value}: {reason}")]
    InvalidConfig {
        /// Field name in the config struct.
        field: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// Image or grid dimensions that are zero or inconsistent.
    #[error("invalid dimensions: {0}")]
    InvalidDimensions(String),
}

/// A malformed PNPB file (see [`crate::pnpb`]).
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum PnpbError {
    /// The file ended before a field could be read.
    #[error("PNPB truncated: {what} needs bytes {start}..{end}, file has {len}")]
    Truncated {
        /// The field being read.
        what: String,
        /// First byte of the field.
        start: usize,
        /// One past the last byte of the field.
        end: usize,
        /// File length.
        len: usize,
    },
    /// A magic number or version that is not PNPB v1.
    #[error("PNPB bad header: {0}")]
    BadHeader(String),
    /// A record field with an impossible value.
    #[error("PNPB record {record}: {what}")]
    BadRecord {
        /// Record index.
        record: usize,
        /// What is wrong.
        what: String,
    },
}
