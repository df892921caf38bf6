//! Typed errors of the shard container. Every variant names the file (or `<memory>`) and,
//! where it applies, the record and field that are wrong.

use std::path::PathBuf;

/// Anything that can go wrong reading, writing or verifying shards.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// An operating-system I/O error on `path`.
    #[error("{path}: {source}")]
    Io {
        /// File or directory involved.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The bytes do not start with the shard magic.
    #[error("{path}: not a geloc shard (bad magic)")]
    NotAShard {
        /// File involved.
        path: PathBuf,
    },
    /// The major version is not one this reader knows.
    #[error("{path}: unsupported shard version {major}.{minor} (this reader reads 1.x)")]
    UnsupportedVersion {
        /// File involved.
        path: PathBuf,
        /// Major version in the file.
        major: u16,
        /// Minor version in the file.
        minor: u16,
    },
    /// The header sets flags this reader does not understand.
    #[error("{path}: unsupported header flags {flags:#x}")]
    UnsupportedFlags {
        /// File involved.
        path: PathBuf,
        /// Flags in the file.
        flags: u64,
    },
    /// The file is shorter than it declares, or its footer is missing.
    #[error("{path}: truncated shard: {detail}")]
    Truncated {
        /// File involved.
        path: PathBuf,
        /// What is missing.
        detail: String,
    },
    /// The header checksum or the metadata digest (schema, index, keys, footer) is wrong.
    #[error("{path}: {section} checksum mismatch (file corrupted)")]
    MetadataChecksumMismatch {
        /// File involved.
        path: PathBuf,
        /// `header` or `metadata`.
        section: &'static str,
    },
    /// A record's bytes do not match its xxh3 checksum.
    #[error("{shard}: record {record}: checksum mismatch (record corrupted)")]
    ChecksumMismatch {
        /// Shard file.
        shard: PathBuf,
        /// Record id within the shard.
        record: u64,
    },
    /// The file is structurally inconsistent.
    #[error("{path}: malformed shard: {detail}")]
    Malformed {
        /// File involved.
        path: PathBuf,
        /// What is inconsistent.
        detail: String,
    },
    /// A declared length exceeds the configured [`crate::Limits`].
    #[error("{path}: {what} = {value} exceeds the limit {limit}")]
    LimitExceeded {
        /// File involved.
        path: PathBuf,
        /// Which quantity.
        what: &'static str,
        /// Declared value.
        value: u64,
        /// Configured limit.
        limit: u64,
    },
    /// A record's content violates the schema (raised by readers and writers).
    #[error("{path}: record {record}, field '{field}': {detail}")]
    BadField {
        /// File involved.
        path: PathBuf,
        /// Record id (within the shard, or the push count for writers).
        record: u64,
        /// Field name.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// The schema itself is invalid.
    #[error("invalid schema: {0}")]
    Schema(String),
    /// A field name that the schema does not have.
    #[error("no field named '{0}' in the schema")]
    NoSuchField(String),
    /// A record id past the end.
    #[error("{path}: record {id} out of range (shard has {count})")]
    OutOfRange {
        /// File involved.
        path: PathBuf,
        /// Requested id.
        id: u64,
        /// Number of records.
        count: u64,
    },
    /// A key occurs twice in one shard.
    #[error("{path}: duplicate key '{key}'")]
    DuplicateKey {
        /// File involved.
        path: PathBuf,
        /// The key.
        key: String,
    },
    /// The manifest is unreadable or disagrees with the shards.
    #[error("{path}: manifest: {detail}")]
    Manifest {
        /// Manifest or shard path.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// A completed shard left by an earlier run does not match the records pushed now.
    #[error("{path}: existing shard does not match this input: {detail} (delete it to rebuild)")]
    ResumeMismatch {
        /// Shard file.
        path: PathBuf,
        /// First difference.
        detail: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = ShardError> = std::result::Result<T, E>;

impl ShardError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ShardError::Io { path: path.into(), source }
    }
}
