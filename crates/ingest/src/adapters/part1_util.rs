//! Helpers shared by the part-1 adapters (CO3D, MegaDepth, ARKitScenes, ScanNet++, Waymo):
//! sorted directory listings, [`Skip`] construction, colour-image loading with size checks
//! and an 8-bit mask decoder. No camera-convention arithmetic lives here.

use std::path::{Path, PathBuf};

use crate::adapter::{AdapterError, RgbImage, SceneItem, Skip};
use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::image_size::image_dimensions;
use crate::limits::{read_file, Limits};

/// Entries of `dir`, sorted by path.
pub(crate) fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, AdapterError> {
    let io = |source| AdapterError::Io { path: dir.to_path_buf(), source };
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        v.push(e.map_err(io)?.path());
    }
    v.sort();
    Ok(v)
}

/// Sub-directories of `dir` with their UTF-8 names, sorted.
pub(crate) fn sorted_subdirs(dir: &Path) -> Result<Vec<(String, PathBuf)>, AdapterError> {
    Ok(sorted_entries(dir)?
        .into_iter()
        .filter(|p| p.is_dir())
        .filter_map(|p| p.file_name().and_then(|n| n.to_str()).map(|n| (n.to_owned(), p.clone())))
        .collect())
}

/// A frame-level skip item.
pub(crate) fn skip(
    scene: &str,
    frame: &str,
    path: &Path,
    reason: &'static str,
    detail: impl Into<String>,
) -> SceneItem {
    SceneItem::Skipped(Skip {
        scene: scene.to_owned(),
        frame_id: Some(frame.to_owned()),
        path: path.to_path_buf(),
        reason,
        detail: detail.into(),
    })
}

/// A skip built from a reason and a displayable error (the error's text is the detail).
pub(crate) struct FrameFault {
    /// File at fault.
    pub path: PathBuf,
    /// Reason code.
    pub reason: &'static str,
    /// Detail.
    pub detail: String,
}

impl FrameFault {
    /// A fault for `path`.
    pub fn new(path: &Path, reason: &'static str, detail: impl ToString) -> Self {
        Self { path: path.to_path_buf(), reason, detail: detail.to_string() }
    }

    /// The skip item of this fault.
    pub fn into_item(self, scene: &str, frame: &str) -> SceneItem {
        skip(scene, frame, &self.path, self.reason, self.detail)
    }
}

/// Reads an encoded colour image and its size; a missing file is `missing_image`, an
/// unreadable or undecodable header `bad_image`.
pub(crate) fn load_rgb(path: &Path, limits: &Limits) -> Result<(RgbImage, u32, u32), FrameFault> {
    if !path.is_file() {
        return Err(FrameFault::new(path, "missing_image", "image file not found"));
    }
    let bytes = read_file(path, Format::Image, limits)
        .map_err(|e| FrameFault::new(path, "bad_image", e))?;
    let (encoding, w, h) = image_dimensions(&bytes).map_err(|e| {
        FrameFault::new(path, "bad_image", FormatError::new(path, Format::Image, e))
    })?;
    Ok((RgbImage { bytes, encoding }, w, h))
}

/// An 8-bit single-channel image (mask), row-major.
pub(crate) struct Gray8 {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Samples.
    pub data: Vec<u8>,
}

/// Decodes an 8-bit grayscale PNG (masks); other colour types are refused.
pub(crate) fn read_mask_png(path: &Path, limits: &Limits) -> Result<Gray8, FormatError> {
    let bytes = read_file(path, Format::Image, limits)?;
    decode_mask_png(&bytes, limits).with_path(path, Format::Image)
}

fn decode_mask_png(bytes: &[u8], limits: &Limits) -> Result<Gray8, ErrorKind> {
    let budget = usize::try_from(limits.max_array_bytes).unwrap_or(usize::MAX);
    let mut dec = png::Decoder::new_with_limits(bytes, png::Limits { bytes: budget });
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(|e| ErrorKind::decode("PNG", e))?;
    let info = reader.info();
    let (w, h) = (info.width, info.height);
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Eight {
        return Err(ErrorKind::Unsupported(format!(
            "mask PNG is {:?} {:?}, expected 8-bit grayscale",
            info.color_type, info.bit_depth
        )));
    }
    let n = limits.array_bytes(&[u64::from(w), u64::from(h)], 1)? as usize;
    let mut buf = vec![0u8; reader.output_buffer_size().max(n)];
    let out = reader.next_frame(&mut buf).map_err(|e| ErrorKind::decode("PNG", e))?;
    let row = out.line_size;
    let mut data = Vec::with_capacity(n);
    for r in 0..h as usize {
        let line = buf
            .get(r * row..r * row + w as usize)
            .ok_or_else(|| ErrorKind::Invalid("PNG row out of range".into()))?;
        data.extend_from_slice(line);
    }
    Ok(Gray8 { width: w, height: h, data })
}
