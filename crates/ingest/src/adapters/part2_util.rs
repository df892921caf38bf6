//! Helpers shared by the part-2 adapters (StaticThings3D, Habitat, BlendedMVS, WildRGB-D,
//! RealEstate10K external depth): sorted directory listings that ignore the writers'
//! ground-truth folder, [`Skip`] construction, colour-image loading with a truncation check,
//! and depth-map checks. No camera-convention arithmetic lives here.

use std::path::{Path, PathBuf};

use geloc_core::DepthMap;

use crate::adapter::{AdapterError, RgbImage, SceneItem, Skip};
use crate::error::{Format, FormatError};
use crate::formats::image_size::{image_dimensions, ImageEncoding};
use crate::limits::{read_file, Limits};

/// Folder written by the layout writers next to a native layout (never a scene).
pub(crate) const GROUND_TRUTH_DIR: &str = "_geloc_ground_truth";

/// Entries of `dir`, sorted by path, without the ground-truth folder.
pub(crate) fn entries(dir: &Path) -> Result<Vec<PathBuf>, AdapterError> {
    let io = |source| AdapterError::Io { path: dir.to_path_buf(), source };
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.file_name().is_some_and(|n| n != GROUND_TRUTH_DIR) {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

/// Sub-directories of `dir` with their UTF-8 names, sorted.
pub(crate) fn subdirs(dir: &Path) -> Result<Vec<(String, PathBuf)>, AdapterError> {
    Ok(entries(dir)?
        .into_iter()
        .filter(|p| p.is_dir())
        .filter_map(|p| p.file_name().and_then(|n| n.to_str()).map(|n| (n.to_owned(), p.clone())))
        .collect())
}

/// A frame that could not be turned into a view: the file at fault, a reason code, detail.
#[derive(Debug)]
pub(crate) struct Fault {
    pub path: PathBuf,
    pub reason: &'static str,
    pub detail: String,
}

impl Fault {
    pub(crate) fn new(path: &Path, reason: &'static str, detail: impl ToString) -> Self {
        Self { path: path.to_path_buf(), reason, detail: detail.to_string() }
    }

    pub(crate) fn item(self, scene: &str, frame: &str) -> SceneItem {
        SceneItem::Skipped(Skip {
            scene: scene.to_owned(),
            frame_id: Some(frame.to_owned()),
            path: self.path,
            reason: self.reason,
            detail: self.detail,
        })
    }
}

/// Reads an encoded JPEG / PNG and its size. Missing file: `missing_image`; unreadable,
/// undecodable header or a truncated file (a JPEG not ending with the EOI marker, a PNG not
/// ending with its IEND chunk): `bad_image`.
pub(crate) fn load_rgb(path: &Path, limits: &Limits) -> Result<(RgbImage, u32, u32), Fault> {
    if !path.is_file() {
        return Err(Fault::new(path, "missing_image", "image file not found"));
    }
    let bytes =
        read_file(path, Format::Image, limits).map_err(|e| Fault::new(path, "bad_image", e))?;
    let (encoding, w, h) = image_dimensions(&bytes)
        .map_err(|e| Fault::new(path, "bad_image", FormatError::new(path, Format::Image, e)))?;
    let complete = match encoding {
        // Trailing padding after EOI occurs in the wild; accept up to 64 bytes of it.
        ImageEncoding::Jpeg => bytes.windows(2).rev().take(64).any(|w| w == [0xff, 0xd9]),
        ImageEncoding::Png => bytes.ends_with(&[0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82]),
    };
    if !complete {
        return Err(Fault::new(
            path,
            "bad_image",
            format!("{}: image: truncated ({encoding:?} end marker missing)", path.display()),
        ));
    }
    if w == 0 || h == 0 {
        return Err(Fault::new(
            path,
            "bad_image",
            format!("{}: empty image {w}x{h}", path.display()),
        ));
    }
    Ok((RgbImage { bytes, encoding }, w, h))
}

/// Builds a depth map of `w x h` from f32 values that must match the image size; NaN,
/// infinite and negative values are zeroed (counted in the returned total).
pub(crate) fn depth_f32(
    path: &Path,
    (dw, dh): (usize, usize),
    (w, h): (u32, u32),
    data: Vec<f32>,
) -> Result<(DepthMap, usize), Fault> {
    if (dw, dh) != (w as usize, h as usize) {
        return Err(Fault::new(
            path,
            "depth_size_mismatch",
            format!("{}: depth is {dw}x{dh}, image is {w}x{h}", path.display()),
        ));
    }
    let (d, s) = DepthMap::from_f32(dw, dh, data)
        .map_err(|e| Fault::new(path, "bad_depth", format!("{}: {e}", path.display())))?;
    Ok((d, s.non_finite + s.negative))
}
