//! The view store: normalised views of one dataset on the geloc-shard container
//! (docs/VIEW_STORE.md).
//!
//! This module owns the record schema ([`view_schema`]), the store metadata written next to
//! the shard set's `manifest.json` ([`StoreMeta`], `store.json`), the typed view read back
//! ([`StoredView`]) and the store's errors ([`StoreError`]). [`writer`] encodes and appends
//! views ([`ViewStoreWriter`]); [`reader`] opens a store and decodes views
//! ([`ViewStoreReader`]); [`rgb`] holds the image policy and the RGB8 decoder.
//!
//! A store holds one dataset. Records are scene-clustered: scenes in byte order of their
//! ids, and within a scene views in byte order of their frame ids. The record key is
//! `"<dataset>/<scene>/<frame_id>"`.

use std::path::PathBuf;

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use geloc_shard::{DType, FieldSpec, Schema, ShardError};
use serde::{Deserialize, Serialize};

use crate::adapter::DepthSource;

pub mod reader;
pub mod rgb;
pub mod writer;

pub use reader::{SceneViews, ViewStoreReader};
pub use rgb::{Rgb8, RgbEncoding, RgbPolicy};
pub use writer::{
    encode_view, encode_view_owned, EncodeError, EncodedView, ResumePoint, StoreOptions,
    ViewStoreWriter,
};

/// Name of the shard schema of view records (changes when the record layout changes).
pub const VIEW_SCHEMA_NAME: &str = "geloc-views-v1";
/// File name prefix of the store's shards (`views-00000.gshd`, ...).
pub const SHARD_PREFIX: &str = "views";
/// File name of the store metadata inside the store directory.
pub const STORE_META_NAME: &str = "store.json";
/// The `format` value of `store.json`.
pub const STORE_FORMAT: &str = "geloc-view-store";
/// zstd level of the depth field (fixed: it is part of the schema).
pub const DEPTH_ZSTD_LEVEL: i32 = 3;
/// Largest `store.json` accepted, in bytes.
pub const MAX_META_BYTES: u64 = 256 << 20;

/// The record schema of every view store shard (field order is the record order).
///
/// | field | dtype | shape | notes |
/// |---|---|---|---|
/// | `dataset`, `scene`, `frame_id` | utf8 | | the key's parts |
/// | `rgb` | bytes | | encoded image ([`RgbEncoding`]) |
/// | `rgb_encoding` | utf8 | | `jpeg` or `png` |
/// | `width`, `height` | u32 | [] | image size in pixels |
/// | `depth` | f32 | [h, w] | zstd, z-depth, 0 = invalid; `[0, 0]` when absent |
/// | `intrinsics` | f64 | `[4]` | fx, fy, cx, cy (pixel-centre convention) |
/// | `world_from_cam` | f64 | `[16]` | 4x4 row-major camera-to-world |
/// | `metric`, `has_depth`, `depth_source` | u8 | [] | 0/1, 0/1, 0 none 1 dataset 2 external |
/// | `source` | utf8 | | source file, relative to the dataset root when under it |
/// | `preprocessing` | utf8 | | compact JSON of what was done to the view |
pub fn view_schema() -> Schema {
    let fields = vec![
        FieldSpec::utf8("dataset"),
        FieldSpec::utf8("scene"),
        FieldSpec::utf8("frame_id"),
        FieldSpec::bytes("rgb"),
        FieldSpec::utf8("rgb_encoding"),
        FieldSpec::array("width", DType::U32, &[]),
        FieldSpec::array("height", DType::U32, &[]),
        FieldSpec::array("depth", DType::F32, &[None, None]).zstd(DEPTH_ZSTD_LEVEL),
        FieldSpec::array("intrinsics", DType::F64, &[Some(4)]),
        FieldSpec::array("world_from_cam", DType::F64, &[Some(16)]),
        FieldSpec::array("metric", DType::U8, &[]),
        FieldSpec::array("has_depth", DType::U8, &[]),
        FieldSpec::array("depth_source", DType::U8, &[]),
        FieldSpec::utf8("source"),
        FieldSpec::utf8("preprocessing"),
    ];
    Schema { name: VIEW_SCHEMA_NAME.to_owned(), fields }
}

/// The record key of a view: `"<dataset>/<scene>/<frame_id>"`.
pub fn view_key(dataset: &str, scene: &str, frame_id: &str) -> String {
    format!("{dataset}/{scene}/{frame_id}")
}

/// The `depth_source` code stored in a record.
pub fn depth_source_code(s: DepthSource) -> u8 {
    match s {
        DepthSource::None => 0,
        DepthSource::Dataset => 1,
        DepthSource::External => 2,
    }
}

/// The [`DepthSource`] of a stored code, `None` for unknown codes.
pub fn depth_source_from_code(c: u8) -> Option<DepthSource> {
    match c {
        0 => Some(DepthSource::None),
        1 => Some(DepthSource::Dataset),
        2 => Some(DepthSource::External),
        _ => None,
    }
}

/// One scene of a store: its records are `first_record .. first_record + views`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneEntry {
    /// Scene id.
    pub name: String,
    /// Split assigned by the manifest (`None` without a manifest or split rules).
    pub split: Option<String>,
    /// Global record id of the scene's first view.
    pub first_record: u64,
    /// Number of views stored.
    pub views: u64,
}

/// Hashes of the manifest a store was built with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestInfo {
    /// The manifest's file name (no directory, so stores are machine-independent).
    pub file: String,
    /// xxh3-64 of the manifest file bytes, 16 hex digits.
    pub file_xxh3: String,
    /// xxh3-64 of the parsed manifest's canonical JSON, 16 hex digits.
    pub config_xxh3: String,
}

/// Skip totals recorded in `store.json` (details in `ingest_log.json`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkipTotals {
    /// Frames skipped.
    pub frames: u64,
    /// Whole scenes skipped (the adapter returned an error).
    pub scenes: u64,
}

/// `store.json`: what the store holds and how it was made. Deterministic (no timestamps,
/// no absolute paths).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoreMeta {
    /// Always [`STORE_FORMAT`].
    pub format: String,
    /// Metadata version (1).
    pub version: u32,
    /// Record schema name ([`VIEW_SCHEMA_NAME`]).
    pub schema: String,
    /// Adapter name.
    pub dataset: String,
    /// Adapter description.
    pub description: String,
    /// Whether the dataset is metric.
    pub metric: bool,
    /// Whether the dataset provides depth.
    pub has_depth: bool,
    /// The manifest used, if any.
    pub manifest: Option<ManifestInfo>,
    /// The effective configuration (everything that determines the store's bytes).
    pub config: serde_json::Value,
    /// xxh3-64 of the canonical JSON of `config`, 16 hex digits.
    pub config_xxh3: String,
    /// Total views stored.
    pub views: u64,
    /// Scenes with at least one stored view, in store order.
    pub scenes: Vec<SceneEntry>,
    /// Skip totals.
    pub skipped: SkipTotals,
}

/// A view read back from a store.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredView {
    /// Record key (`dataset/scene/frame_id`).
    pub key: String,
    /// Adapter name.
    pub dataset: String,
    /// Scene id.
    pub scene: String,
    /// Frame id.
    pub frame_id: String,
    /// Encoded image bytes.
    pub rgb: Vec<u8>,
    /// Their encoding.
    pub rgb_encoding: RgbEncoding,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Depth at the image resolution, if the view has depth.
    pub depth: Option<DepthMap>,
    /// Where the depth came from.
    pub depth_source: DepthSource,
    /// Pinhole intrinsics (pixel-centre convention).
    pub intrinsics: Intrinsics,
    /// Camera-to-world pose.
    pub world_from_cam: WorldFromCam,
    /// The stored camera-to-world matrix, row-major, exactly as written.
    pub world_from_cam_matrix: [f64; 16],
    /// Whether depth and poses are metric.
    pub metric: bool,
    /// Source file (relative to the dataset root when it was under it).
    pub source: String,
    /// The preprocessing JSON of the record.
    pub preprocessing: String,
}

impl StoredView {
    /// Decode the image to 8-bit RGB (bounded by `max_pixels`).
    pub fn decode_rgb8(&self, max_pixels: u64) -> Result<Rgb8, StoreError> {
        rgb::decode_rgb8(&self.rgb, self.rgb_encoding, max_pixels)
            .map_err(|detail| StoreError::Image { key: self.key.clone(), detail })
    }
}

/// Errors of the view store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// An error of the shard container (names the shard file and record).
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// An operating-system error.
    #[error("{}: {source}", path.display())]
    Io {
        /// File or directory.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// `store.json` is missing, unreadable or disagrees with the shard set.
    #[error("{}: view store metadata: {detail}", path.display())]
    Meta {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// A record decodes but violates the view store's rules.
    #[error("{}: record {record} ('{key}'), field '{field}': {detail}", shard.display())]
    BadRecord {
        /// Shard file.
        shard: PathBuf,
        /// Record id within the shard.
        record: u64,
        /// Record key.
        key: String,
        /// Field name.
        field: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// Views pushed out of order (scenes and frames must be strictly increasing).
    #[error("view '{key}' pushed out of order: {detail}")]
    Order {
        /// Key of the offending view.
        key: String,
        /// Why.
        detail: String,
    },
    /// An image could not be decoded.
    #[error("view '{key}': image: {detail}")]
    Image {
        /// Record key.
        key: String,
        /// Decoder message.
        detail: String,
    },
    /// Resuming found state that does not match this run.
    #[error("{}: cannot resume: {detail}", path.display())]
    Resume {
        /// Store directory or file.
        path: PathBuf,
        /// What differs.
        detail: String,
    },
}

/// xxh3-64 of `bytes` as 16 lowercase hex digits.
pub fn xxh3_hex(bytes: &[u8]) -> String {
    format!("{:016x}", geloc_shard::hash::xxh3_64(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_is_valid_and_codes_round_trip() {
        view_schema().validate().unwrap();
        for s in [DepthSource::None, DepthSource::Dataset, DepthSource::External] {
            assert_eq!(depth_source_from_code(depth_source_code(s)), Some(s));
        }
        assert_eq!(depth_source_from_code(3), None);
        assert_eq!(view_key("a", "b/c", "d"), "a/b/c/d");
    }
}
