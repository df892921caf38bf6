//! The training-shard record schema (one record per view, key `dataset/scene/frame`) and
//! its metadata; field by field in docs/TRAINING_SHARDS.md.

use geloc_shard::{DType, FieldSpec, Schema};
use serde::{Deserialize, Serialize};

use crate::TrainError;

/// Schema name of training-shard sets.
pub const SCHEMA_NAME: &str = "geloc-train-views-v1";

/// Flag bit: depth and translation are metric.
pub const FLAG_METRIC: u32 = 1;
/// Flag bit: the view has depth (its points grid is present).
pub const FLAG_HAS_DEPTH: u32 = 2;
/// Flag bit: the view is portrait (its buckets are `h x 512`).
pub const FLAG_PORTRAIT: u32 = 4;

/// Field order of the schema (the reader relies on it).
pub const FIELDS: [&str; 9] =
    ["jpeg", "size", "K", "world_from_cam", "points", "valid", "flags", "buckets", "meta"];

/// Storage precision of the points grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PointsDType {
    /// IEEE binary32 (default).
    #[default]
    F32,
    /// IEEE binary16 (half the bytes; ~1e-3 relative precision).
    F16,
}

/// The schema for a points precision.
pub fn train_schema(points: PointsDType) -> Result<Schema, TrainError> {
    let pdt = match points {
        PointsDType::F32 => DType::F32,
        PointsDType::F16 => DType::F16,
    };
    Ok(Schema::new(
        SCHEMA_NAME,
        vec![
            FieldSpec::bytes("jpeg"),
            FieldSpec::array("size", DType::U32, &[Some(2)]),
            FieldSpec::array("K", DType::F64, &[Some(4)]),
            FieldSpec::array("world_from_cam", DType::F64, &[Some(4), Some(4)]),
            FieldSpec::array("points", pdt, &[None, None, Some(3)]),
            FieldSpec::array("valid", DType::U8, &[None, None]),
            FieldSpec::array("flags", DType::U32, &[]),
            FieldSpec::array("buckets", DType::U16, &[]),
            FieldSpec::utf8("meta"),
        ],
    )?)
}

/// Provenance of a view's canonical image (the `meta` field, compact JSON in this key order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewMeta {
    /// Dataset name.
    pub dataset: String,
    /// Scene name.
    pub scene: String,
    /// Frame id.
    pub frame: String,
    /// Source image (width, height) in the view store.
    pub source_size: [usize; 2],
    /// Step-1 principal-point crop in source pixels: left, top, width, height.
    pub pp_crop: [usize; 4],
    /// Step-4 scale factor (DUSt3R's, including its `+ 1e-8`).
    pub scale: f64,
    /// Step-5 crop in rescaled pixels: left, top, width, height.
    pub final_crop: [usize; 4],
    /// JPEG quality used to encode the canonical image.
    pub jpeg_quality: u8,
    /// Chroma subsampling of the canonical image, `"4:2:0"` or `"4:4:4"` (absent in sets
    /// written before it was recorded, which are all 4:4:4).
    #[serde(default = "legacy_subsampling")]
    pub jpeg_subsampling: String,
}

fn legacy_subsampling() -> String {
    crate::jpeg::Subsampling::S444.name().into()
}
