//! Shared plumbing of the StaticThings3D, Habitat, BlendedMVS, RealEstate10K and WildRGB-D
//! writers: rendering a scene, writing files, encoding 8-bit images, and the per-scene
//! `ground_truth.json` that round-trip tests compare an adapter's output with.
//!
//! No camera-convention arithmetic lives here: each writer converts from geloc's convention
//! to its dataset's own.
//!
//! Ground truth, outside every native layout:
//!
//! ```text
//! <out>/_geloc_ground_truth/<scene with '/' as '__'>.json
//! <out>/_geloc_ground_truth/<scene with '/' as '__'>/<frame with '/' as '__'>.f32
//! ```
//!
//! The JSON holds `dataset`, `scene` (the adapter's scene id) and `frames`, each with
//! `frame_id` (the adapter's frame id), `width`, `height`, `intrinsics` `[fx, fy, cx, cy]`
//! (pixel-centre convention, at the delivered resolution), `world_from_cam` (4x4 row-major,
//! OpenCV axes), `metric`, and `depth`: the path (relative to the JSON's directory) of the
//! exact z-depth as raw little-endian f32, row-major, 0 = invalid, or `null` when the
//! adapter delivers no depth.

use std::path::{Path, PathBuf};

use geloc_synth::{Frame, Rig, Scene, SceneSpec};
use serde::Serialize;

use crate::LayoutError;

/// Directory (under the output root) that holds the ground truth.
pub const GROUND_TRUTH_DIR: &str = "_geloc_ground_truth";

/// One frame of a ground-truth file.
#[derive(Debug, Clone, Serialize)]
pub struct GtFrame {
    /// The adapter's frame id.
    pub frame_id: String,
    /// Width of the delivered image.
    pub width: usize,
    /// Height of the delivered image.
    pub height: usize,
    /// `[fx, fy, cx, cy]`, pixel-centre convention.
    pub intrinsics: [f64; 4],
    /// Camera-to-world 4x4, row-major.
    pub world_from_cam: [[f64; 4]; 4],
    /// Whether the dataset is metric.
    pub metric: bool,
    /// Relative path of the raw f32 depth, if depth is delivered.
    pub depth: Option<String>,
}

/// A scene's ground truth, being assembled.
#[derive(Debug)]
pub struct GroundTruth {
    out: PathBuf,
    dataset: &'static str,
    scene: String,
    frames: Vec<GtFrame>,
    files: usize,
}

#[derive(Serialize)]
struct GtFile<'a> {
    dataset: &'static str,
    scene: &'a str,
    frames: &'a [GtFrame],
}

fn safe(s: &str) -> String {
    s.replace('/', "__")
}

impl GroundTruth {
    /// Starts the ground truth of `scene` (the adapter's scene id) under `out`.
    pub fn new(out: &Path, dataset: &'static str, scene: &str) -> Self {
        Self {
            out: out.to_path_buf(),
            dataset,
            scene: scene.to_owned(),
            frames: Vec::new(),
            files: 0,
        }
    }

    /// Adds a frame; `depth` (at the delivered resolution) is written as raw f32 when given.
    pub fn add(
        &mut self,
        frame_id: &str,
        frame: &Frame,
        metric: bool,
        depth: Option<&[f32]>,
    ) -> Result<(), LayoutError> {
        let depth_rel = match depth {
            None => None,
            Some(d) => {
                let rel = format!("{}/{}.f32", safe(&self.scene), safe(frame_id));
                let bytes: Vec<u8> = d.iter().flat_map(|v| v.to_le_bytes()).collect();
                write_file(&self.out.join(GROUND_TRUTH_DIR).join(&rel), &bytes)?;
                self.files += 1;
                Some(rel)
            }
        };
        let k = frame.intrinsics;
        let m = frame.world_from_cam.matrix4();
        let mut w = [[0.0; 4]; 4];
        for (r, row) in w.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = m[(r, c)];
            }
        }
        self.frames.push(GtFrame {
            frame_id: frame_id.to_owned(),
            width: frame.width,
            height: frame.height,
            intrinsics: [k.fx, k.fy, k.cx, k.cy],
            world_from_cam: w,
            metric,
            depth: depth_rel,
        });
        Ok(())
    }

    /// Writes the JSON; returns the number of files written (JSON plus depth files).
    pub fn finish(self) -> Result<usize, LayoutError> {
        let file = GtFile { dataset: self.dataset, scene: &self.scene, frames: &self.frames };
        let json = serde_json::to_vec_pretty(&file).map_err(|e| LayoutError::Encode {
            what: "ground truth JSON",
            detail: e.to_string(),
        })?;
        let path = self.out.join(GROUND_TRUTH_DIR).join(format!("{}.json", safe(&self.scene)));
        write_file(&path, &json)?;
        Ok(self.files + 1)
    }
}

/// Writes `bytes` to `path`, creating parent directories.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), LayoutError> {
    let io = |source| LayoutError::Io { path: path.to_path_buf(), source };
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(io)?;
    }
    std::fs::write(path, bytes).map_err(io)
}

/// Renders scene `index` of a layout: seed derived from `seed` and `index`.
pub fn render(
    rig: Rig,
    frames: usize,
    width: usize,
    height: usize,
    seed: u64,
    index: usize,
    holes: bool,
) -> Result<(Scene, Vec<Frame>), LayoutError> {
    let scene_seed = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(index as u64 + 1);
    let mut spec = SceneSpec::new(rig, frames, width, height, scene_seed);
    spec.holes = holes;
    let scene = Scene::generate(&spec)?;
    let rendered = scene.render_all()?;
    Ok((scene, rendered))
}

/// Validates the common spec fields and returns `(width, height)` with defaults.
pub fn size(
    spec: &crate::LayoutSpec,
    default: (usize, usize),
) -> Result<(usize, usize), LayoutError> {
    if spec.scenes == 0 || spec.frames == 0 {
        return Err(LayoutError::InvalidSpec("scenes and frames must be positive".into()));
    }
    let w = spec.width.unwrap_or(default.0);
    let h = spec.height.unwrap_or(default.1);
    if w == 0 || h == 0 {
        return Err(LayoutError::InvalidSpec(format!("image size {w}x{h}")));
    }
    Ok((w, h))
}

/// Encodes 8-bit RGB as PNG.
pub fn png_rgb(w: usize, h: usize, rgb: &[u8]) -> Result<Vec<u8>, LayoutError> {
    png_bytes(w, h, png::ColorType::Rgb, png::BitDepth::Eight, rgb)
}

/// Encodes 8-bit grey as PNG.
pub fn png_grey8(w: usize, h: usize, grey: &[u8]) -> Result<Vec<u8>, LayoutError> {
    png_bytes(w, h, png::ColorType::Grayscale, png::BitDepth::Eight, grey)
}

/// Encodes 16-bit grey as PNG (samples big-endian, as PNG stores them).
pub fn png_grey16(w: usize, h: usize, grey: &[u16]) -> Result<Vec<u8>, LayoutError> {
    let bytes: Vec<u8> = grey.iter().flat_map(|v| v.to_be_bytes()).collect();
    png_bytes(w, h, png::ColorType::Grayscale, png::BitDepth::Sixteen, &bytes)
}

fn png_bytes(
    w: usize,
    h: usize,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<Vec<u8>, LayoutError> {
    let err = |e: png::EncodingError| LayoutError::Encode { what: "PNG", detail: e.to_string() };
    let dim = |v: usize| {
        u32::try_from(v).map_err(|_| LayoutError::InvalidSpec(format!("image side {v}")))
    };
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, dim(w)?, dim(h)?);
    enc.set_color(color);
    enc.set_depth(depth);
    let mut writer = enc.write_header().map_err(err)?;
    writer.write_image_data(data).map_err(err)?;
    writer.finish().map_err(err)?;
    Ok(out)
}

/// Encodes 8-bit RGB as baseline JPEG at `quality`.
pub fn jpeg_rgb(w: usize, h: usize, rgb: &[u8], quality: u8) -> Result<Vec<u8>, LayoutError> {
    let dim = |v: usize| {
        u32::try_from(v).map_err(|_| LayoutError::InvalidSpec(format!("image side {v}")))
    };
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode(rgb, dim(w)?, dim(h)?, image::ExtendedColorType::Rgb8)
        .map_err(|e| LayoutError::Encode { what: "JPEG", detail: e.to_string() })?;
    Ok(out)
}

/// Single-channel EXR named `Y` (as OpenCV writes greyscale), half or full float samples.
pub fn exr_grey(w: usize, h: usize, data: &[f32], half: bool) -> Result<Vec<u8>, LayoutError> {
    use exr::prelude::{
        AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, SmallVec,
        WritableImage,
    };
    let samples = if half {
        FlatSamples::F16(data.iter().map(|&v| half::f16::from_f32(v)).collect())
    } else {
        FlatSamples::F32(data.to_vec())
    };
    let channels = AnyChannels::sort(SmallVec::from_vec(vec![AnyChannel::new("Y", samples)]));
    let layer = Layer::new((w, h), LayerAttributes::default(), Encoding::FAST_LOSSLESS, channels);
    let mut out = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_buffered(&mut out)
        .map_err(|e| LayoutError::Encode { what: "EXR", detail: e.to_string() })?;
    Ok(out.into_inner())
}

/// Formats a float with the shortest representation that round-trips (Rust's `{}` for f64).
pub fn num(v: f64) -> String {
    let s = format!("{v}");
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}
