//! Typed errors of the training-shard builder and reader.

use std::path::PathBuf;

/// Anything that can go wrong building or reading training shards.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A container error (I/O, checksum mismatch naming shard and record, malformed file).
    #[error(transparent)]
    Shard(#[from] geloc_shard::ShardError),
    /// A geometry error from the resolution pipeline.
    #[error("geometry: {0}")]
    Core(#[from] geloc_core::CoreError),
    /// A correspondence / unprojection error.
    #[error("correspondences: {0}")]
    Corr(#[from] geloc_corr3d2d::Corr3d2dError),
    /// A short side that is not one of 384, 336, 288, 256, 160.
    #[error("no bucket with short side {short} (expected 384, 336, 288, 256 or 160)")]
    BadBucket {
        /// The requested short side.
        short: usize,
    },
    /// A view key that is not `dataset/scene/frame`.
    #[error("view key '{key}': {detail}")]
    BadKey {
        /// The key.
        key: String,
        /// What is wrong.
        detail: String,
    },
    /// The view source could not deliver a view.
    #[error("view '{key}': {detail}")]
    Source {
        /// The view key.
        key: String,
        /// What went wrong.
        detail: String,
    },
    /// JPEG encoding or decoding failed.
    #[error("{shard}: record {record}: JPEG: {detail}")]
    Jpeg {
        /// Shard file (or `<build>` while encoding).
        shard: PathBuf,
        /// Record id within the shard.
        record: u64,
        /// Decoder message.
        detail: String,
    },
    /// A record whose fields are inconsistent with the training-shard schema.
    #[error("{shard}: record {record}: field '{field}': {detail}")]
    BadRecord {
        /// Shard file.
        shard: PathBuf,
        /// Record id within the shard.
        record: u64,
        /// Field name.
        field: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// The shard set is not a training-shard set (schema name or fields differ).
    #[error("{path}: not a training-shard set: {detail}")]
    WrongSchema {
        /// Manifest path.
        path: PathBuf,
        /// What differs.
        detail: String,
    },
    /// A view was asked for a bucket it does not serve.
    #[error("view '{key}' does not serve bucket {bucket} (it serves short sides {served:?})")]
    NotServed {
        /// View key.
        key: String,
        /// The bucket.
        bucket: geloc_core::Bucket,
        /// Short sides it serves.
        served: Vec<usize>,
    },
    /// No view with this key in the set.
    #[error("no view '{0}' in the training set")]
    NoSuchView(String),
    /// A resumed build whose kept shards do not hold the views this input puts first.
    #[error("{path}: resume: {detail} (delete the output directory to rebuild)")]
    Resume {
        /// Output directory.
        path: PathBuf,
        /// First difference.
        detail: String,
    },
    /// A batch whose output buffers do not match the requests.
    #[error("batch: {0}")]
    Batch(String),
    /// An invalid `--partition i/N` or build option.
    #[error("invalid option: {0}")]
    Option(String),
    /// Partition outputs cannot be merged (a scene in two inputs, a scene outside its
    /// partition, records out of order).
    #[error("{}: cannot merge: {detail}", path.display())]
    Merge {
        /// The input (or output) at fault.
        path: std::path::PathBuf,
        /// What is wrong.
        detail: String,
    },
}
