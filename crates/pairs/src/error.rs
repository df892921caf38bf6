//! The error type of `geloc-pairs`: every variant names the input (file, field, position)
//! and what is wrong with it.

use std::path::PathBuf;

/// Errors of pair mining, import, tables and epoch plans.
#[derive(Debug, thiserror::Error)]
pub enum PairsError {
    /// A DUSt3R mixture string that is not the grammar.
    #[error("mixture string, line {line} column {column} (byte {offset}): expected {expected}, found {found}")]
    Grammar {
        /// Byte offset of the offending token.
        offset: usize,
        /// 1-based line.
        line: usize,
        /// 1-based column (in characters).
        column: usize,
        /// What the parser expected there.
        expected: String,
        /// What it found.
        found: String,
    },
    /// A mixture spec (TOML or parsed string) with an invalid value.
    #[error("mixture spec {source_name}: {field}: {reason}")]
    Spec {
        /// The file or "<string>".
        source_name: String,
        /// The field (dotted path).
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// Plan inputs that do not fit together (missing pair tables, empty components, ...).
    #[error("epoch plan: {0}")]
    Plan(String),
    /// A request outside the plan (step, rank, world size).
    #[error("epoch plan: {what} = {value} is out of range ({reason})")]
    OutOfRange {
        /// The argument.
        what: &'static str,
        /// Its value.
        value: u64,
        /// Valid range or reason.
        reason: String,
    },
    /// Mining input that cannot be used (bad view, bad config).
    #[error("mining scene {scene}: {reason}")]
    Mining {
        /// Scene name.
        scene: String,
        /// What is wrong.
        reason: String,
    },
    /// Geometry error from corr3d2d.
    #[error("mining scene {scene}: {source}")]
    Geometry {
        /// Scene name.
        scene: String,
        /// Underlying error.
        #[source]
        source: geloc_corr3d2d::Corr3d2dError,
    },
    /// A pair table file that cannot be read or written.
    #[error("pair table {path}: {reason}")]
    Table {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A DUSt3R-family pair file with an unexpected layout.
    #[error("pair file {path}: {reason}")]
    Import {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A format error from the npy / npz readers.
    #[error(transparent)]
    Format(#[from] geloc_ingest::FormatError),
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
}
