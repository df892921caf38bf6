//! CO3D annotation files: `frame_annotations.jgz` / `sequence_annotations.jgz`, gzip-compressed
//! JSON lists of the dataclasses in `co3d/dataset/data_types.py`.
//!
//! Values as stored: `viewpoint.R`/`T` are PyTorch3D row-vector world-to-camera
//! (`X_cam = X_world @ R + T`, +X left, +Y up), `focal_length`/`principal_point` in the NDC
//! flavour named by `intrinsics_format` (default `ndc_norm_image_bounds`, CO3Dv2 writes
//! `ndc_isotropic`), `image.size` is `[H, W]`. The decompressed size is bounded by
//! [`Limits::max_file_bytes`].

use std::io::Read;
use std::path::Path;

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::limits::{read_file, Limits};

/// `ImageAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageAnnotation {
    /// Path relative to the dataset root.
    pub path: String,
    /// `[H, W]`.
    pub size: [u32; 2],
}

/// `DepthAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepthAnnotation {
    /// Depth PNG path (float16 bit patterns; `depth = value * scale_adjustment`).
    pub path: String,
    /// Scale factor.
    pub scale_adjustment: f64,
    /// Binary depth-mask PNG path.
    #[serde(default)]
    pub mask_path: Option<String>,
}

/// `MaskAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaskAnnotation {
    /// Foreground-probability PNG path.
    pub path: String,
    /// Soft pixel count.
    #[serde(default)]
    pub mass: Option<f64>,
}

fn default_intrinsics_format() -> String {
    "ndc_norm_image_bounds".to_owned()
}

/// `ViewpointAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewpointAnnotation {
    /// PyTorch3D rotation (row-vector convention).
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// PyTorch3D translation.
    #[serde(rename = "T")]
    pub t: [f64; 3],
    /// NDC focal length.
    pub focal_length: [f64; 2],
    /// NDC principal point.
    pub principal_point: [f64; 2],
    /// `ndc_isotropic` or `ndc_norm_image_bounds`.
    #[serde(default = "default_intrinsics_format")]
    pub intrinsics_format: String,
}

/// `FrameAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameAnnotation {
    /// Sequence name.
    pub sequence_name: String,
    /// 0-based frame number.
    pub frame_number: i64,
    /// Seconds from video start.
    pub frame_timestamp: f64,
    /// Image.
    pub image: ImageAnnotation,
    /// Depth, if any.
    #[serde(default)]
    pub depth: Option<DepthAnnotation>,
    /// Mask, if any.
    #[serde(default)]
    pub mask: Option<MaskAnnotation>,
    /// Camera, if any.
    #[serde(default)]
    pub viewpoint: Option<ViewpointAnnotation>,
    /// Free-form metadata.
    #[serde(default)]
    pub meta: Option<serde_json::Value>,
}

/// `PointCloudAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloudAnnotation {
    /// PLY path.
    pub path: String,
    /// Quality score.
    pub quality_score: f64,
    /// Point count.
    #[serde(default)]
    pub n_points: Option<u64>,
}

/// `SequenceAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceAnnotation {
    /// Sequence name.
    pub sequence_name: String,
    /// Category.
    pub category: String,
    /// Original video, if listed.
    #[serde(default)]
    pub video: Option<serde_json::Value>,
    /// Point cloud, if any.
    #[serde(default)]
    pub point_cloud: Option<PointCloudAnnotation>,
    /// Viewpoint quality score.
    #[serde(default)]
    pub viewpoint_quality_score: Option<f64>,
}

/// Gunzips `bytes` (bounded) and parses the JSON as `T`.
pub fn parse_jgz<T: DeserializeOwned>(bytes: &[u8], limits: &Limits) -> Result<T, ErrorKind> {
    if bytes.len() < 2 || bytes[..2] != [0x1f, 0x8b] {
        let found = String::from_utf8_lossy(&bytes[..bytes.len().min(2)]).into_owned();
        return Err(ErrorKind::BadMagic { expected: "gzip 1f 8b", found });
    }
    let mut json = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .take(limits.max_file_bytes.saturating_add(1))
        .read_to_end(&mut json)
        .map_err(|e| ErrorKind::decode("gzip", e))?;
    Limits::check("decompressed JSON bytes", json.len() as u64, limits.max_file_bytes)?;
    serde_json::from_slice(&json).map_err(|e| ErrorKind::decode("JSON", e))
}

/// Reads `frame_annotations.jgz`.
pub fn read_frame_annotations(
    path: &Path,
    limits: &Limits,
) -> Result<Vec<FrameAnnotation>, FormatError> {
    let bytes = read_file(path, Format::Jgz, limits)?;
    parse_frame_annotations(&bytes, path, limits)
}

/// Parses the bytes of `frame_annotations.jgz` read from `path` (named in errors).
pub fn parse_frame_annotations(
    bytes: &[u8],
    path: &Path,
    limits: &Limits,
) -> Result<Vec<FrameAnnotation>, FormatError> {
    let v: Vec<FrameAnnotation> = parse_jgz(bytes, limits).with_path(path, Format::Jgz)?;
    limits.check_items("frame annotations", v.len() as u64).with_path(path, Format::Jgz)?;
    Ok(v)
}

/// Reads `sequence_annotations.jgz`.
pub fn read_sequence_annotations(
    path: &Path,
    limits: &Limits,
) -> Result<Vec<SequenceAnnotation>, FormatError> {
    let bytes = read_file(path, Format::Jgz, limits)?;
    parse_jgz(&bytes, limits).with_path(path, Format::Jgz)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn gz(s: &str) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        e.write_all(s.as_bytes()).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn defaults_and_errors() {
        let l = Limits::default();
        let j = r#"[{"sequence_name": "s", "frame_number": 3, "frame_timestamp": 0.1,
            "image": {"path": "a/images/frame000004.jpg", "size": [480, 640]},
            "depth": null,
            "viewpoint": {"R": [[1,0,0],[0,1,0],[0,0,1]], "T": [0,0,1], "focal_length": [2, 2], "principal_point": [0, 0]}}]"#;
        let v: Vec<FrameAnnotation> = parse_jgz(&gz(j), &l).unwrap();
        assert_eq!(v[0].viewpoint.as_ref().unwrap().intrinsics_format, "ndc_norm_image_bounds");
        assert!(v[0].depth.is_none() && v[0].mask.is_none());
        assert!(matches!(
            parse_jgz::<Vec<FrameAnnotation>>(j.as_bytes(), &l),
            Err(ErrorKind::BadMagic { .. })
        ));
        let e = parse_jgz::<Vec<FrameAnnotation>>(&gz(&j.replace("\"image\"", "\"img\"")), &l)
            .unwrap_err();
        assert!(e.to_string().contains("image"), "{e}");
        let full = gz(j);
        assert!(parse_jgz::<Vec<FrameAnnotation>>(&full[..full.len() - 9], &l).is_err());
        let tiny = Limits { max_file_bytes: 100, ..l };
        assert!(matches!(
            parse_jgz::<Vec<FrameAnnotation>>(&full, &tiny),
            Err(ErrorKind::TooLarge { .. })
        ));
    }
}
