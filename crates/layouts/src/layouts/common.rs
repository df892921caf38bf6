//! Plumbing shared by every layout writer: rendering a scene and per-scene seeds, file writing
//! with path-carrying errors, PNG / JPEG / EXR encoding, small matrix helpers (world-to-camera
//! split, quaternion of a rotation) and the ground truth that round-trip tests compare an
//! adapter's output with.
//!
//! Nothing here converts dataset conventions: each writer does its own forward conversion.
//!
//! Ground truth, outside every native layout:
//!
//! ```text
//! <out>/_geloc_ground_truth/<scene with '/' as '__'>.json          GtScene
//! <out>/_geloc_ground_truth/<scene with '/' as '__'>/<index:06>.f32  exact depth
//! ```
//!
//! The JSON holds `dataset`, `scene` (the adapter's scene id), `metric` and `frames`, each with
//! `frame_id` (the adapter's frame id), `width`, `height`, `k` `[fx, fy, cx, cy]` (pixel-centre
//! convention, at the delivered resolution), `world_from_cam` (4x4 row-major, OpenCV axes),
//! `depth_f32`: the path (relative to the ground-truth directory) of the exact z-depth as raw
//! little-endian f32, row-major, 0 = invalid, or `null` when the adapter delivers no depth, and
//! `depth_tolerance`, the depth encoding's quantisation class.

use std::path::{Path, PathBuf};

use geloc_core::{Intrinsics, WorldFromCam};
use geloc_synth::{Frame, Rig, Scene, SceneSpec};
use serde::Serialize;

use crate::LayoutError;

/// Directory (under the output root) holding the ground truth of every scene.
pub const GROUND_TRUTH_DIR: &str = "_geloc_ground_truth";

/// Creates `dir` and its parents.
pub fn mkdir(dir: &Path) -> Result<(), LayoutError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| LayoutError::Io { path: dir.to_path_buf(), source })
}

/// Writes `bytes` to `path`, creating parent directories. The bytes go to `<path>.tmp` first
/// and are renamed into place, so a writer killed mid-file never leaves a partial file under
/// its final name (a rerun rewrites it).
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), LayoutError> {
    if let Some(p) = path.parent() {
        mkdir(p)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|source| LayoutError::Io { path: path.to_path_buf(), source })
}

/// The seed of scene `k` of a spec with seed `seed` (SplitMix64 of the pair).
pub fn scene_seed(seed: u64, k: usize) -> u64 {
    let mut z = seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x1234_5678);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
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
pub fn png_gray8(w: usize, h: usize, grey: &[u8]) -> Result<Vec<u8>, LayoutError> {
    png_bytes(w, h, png::ColorType::Grayscale, png::BitDepth::Eight, grey)
}

/// Encodes 16-bit grey as PNG (samples big-endian, as PNG stores them).
pub fn png_gray16(w: usize, h: usize, grey: &[u16]) -> Result<Vec<u8>, LayoutError> {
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

/// Ground truth of one frame, in geloc's conventions, at the resolution the adapter delivers.
#[derive(Debug, Clone, Serialize)]
pub struct GtFrame {
    /// The frame id the adapter is expected to give.
    pub frame_id: String,
    /// Delivered image width.
    pub width: usize,
    /// Delivered image height.
    pub height: usize,
    /// `[fx, fy, cx, cy]`, OpenCV pixel-centre convention.
    pub k: [f64; 4],
    /// Camera-to-world 4x4, row-major, OpenCV axes.
    pub world_from_cam: [[f64; 4]; 4],
    /// Exact z-depth file (raw little-endian f32, `width * height`, 0 = invalid), relative to
    /// the ground-truth directory; `None` when the adapter delivers no depth.
    pub depth_f32: Option<String>,
    /// Depth encoding tolerance class the test should apply (`"f16"`, `"mm"`, `"f32"`, ...).
    pub depth_tolerance: &'static str,
}

/// Ground truth of one scene.
#[derive(Debug, Clone, Serialize)]
pub struct GtScene {
    /// Dataset (adapter) name.
    pub dataset: &'static str,
    /// The scene id the adapter is expected to give.
    pub scene: String,
    /// Whether the adapter must flag the views metric.
    pub metric: bool,
    /// Frames, in the adapter's frame-id order.
    pub frames: Vec<GtFrame>,
}

/// File-name key of a scene id (`/` becomes `__`).
pub fn scene_key(scene: &str) -> String {
    scene.replace('/', "__")
}

/// Path of the exact depth of `frame` of `scene` under `out`, and its name relative to the
/// ground-truth directory.
pub fn gt_depth_path(out: &Path, scene: &str, frame: usize) -> (PathBuf, String) {
    let rel = format!("{}/{frame:06}.f32", scene_key(scene));
    (out.join(GROUND_TRUTH_DIR).join(&rel), rel)
}

/// Writes the exact depth (raw f32 LE) and returns its relative name.
pub fn write_gt_depth(
    out: &Path,
    scene: &str,
    frame: usize,
    depth: &[f32],
) -> Result<String, LayoutError> {
    let (path, rel) = gt_depth_path(out, scene, frame);
    let bytes: Vec<u8> = depth.iter().flat_map(|v| v.to_le_bytes()).collect();
    write(&path, &bytes)?;
    Ok(rel)
}

/// Writes `<out>/_geloc_ground_truth/<scene key>.json`.
pub fn write_gt_scene(out: &Path, gt: &GtScene) -> Result<(), LayoutError> {
    let path = out.join(GROUND_TRUTH_DIR).join(format!("{}.json", scene_key(&gt.scene)));
    let json = serde_json::to_vec_pretty(gt)
        .map_err(|e| LayoutError::Encode { what: "ground truth JSON", detail: e.to_string() })?;
    write(&path, &json)
}

/// A scene's ground truth, being assembled frame by frame (a [`GtScene`] and its depth files).
#[derive(Debug)]
pub struct GroundTruth {
    out: PathBuf,
    scene: GtScene,
    depth_tolerance: &'static str,
    files: usize,
}

impl GroundTruth {
    /// Starts the ground truth of `scene` (the adapter's scene id) under `out`; depths are
    /// compared with the tolerance class `depth_tolerance`.
    pub fn new(
        out: &Path,
        dataset: &'static str,
        scene: &str,
        metric: bool,
        depth_tolerance: &'static str,
    ) -> Self {
        Self {
            out: out.to_path_buf(),
            scene: GtScene { dataset, scene: scene.to_owned(), metric, frames: Vec::new() },
            depth_tolerance,
            files: 0,
        }
    }

    /// Adds a rendered frame delivered as rendered (its size, K and pose); `depth` (at the
    /// delivered resolution) is written as raw f32 when given.
    pub fn add(
        &mut self,
        frame_id: &str,
        frame: &Frame,
        depth: Option<&[f32]>,
    ) -> Result<(), LayoutError> {
        let index = self.scene.frames.len();
        let depth_f32 = match depth {
            None => None,
            Some(d) => {
                self.files += 1;
                Some(write_gt_depth(&self.out, &self.scene.scene, index, d)?)
            }
        };
        self.scene.frames.push(GtFrame {
            frame_id: frame_id.to_owned(),
            width: frame.width,
            height: frame.height,
            k: k4(&frame.intrinsics),
            world_from_cam: m4(&frame.world_from_cam),
            depth_f32,
            depth_tolerance: self.depth_tolerance,
        });
        Ok(())
    }

    /// Writes the JSON; returns the number of files written (JSON plus depth files).
    pub fn finish(self) -> Result<usize, LayoutError> {
        write_gt_scene(&self.out, &self.scene)?;
        Ok(self.files + 1)
    }
}

/// `[fx, fy, cx, cy]` of `k`.
pub fn k4(k: &Intrinsics) -> [f64; 4] {
    [k.fx, k.fy, k.cx, k.cy]
}

/// Row-major 4x4 of a pose.
pub fn m4(pose: &WorldFromCam) -> [[f64; 4]; 4] {
    let m = pose.matrix4();
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m[(r, c)];
        }
    }
    out
}

/// Row-major 3x3 rotation and translation of the world-to-camera transform of `pose`
/// (OpenCV axes), computed directly as `R^T`, `-R^T t`.
pub fn cam_from_world_rt(pose: &WorldFromCam) -> ([[f64; 3]; 3], [f64; 3]) {
    let m = pose.matrix4();
    let mut r = [[0.0; 3]; 3];
    let mut t = [0.0; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = m[(j, i)];
        }
    }
    for i in 0..3 {
        t[i] = -(0..3).map(|j| r[i][j] * m[(j, 3)]).sum::<f64>();
    }
    (r, t)
}

/// Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method).
pub fn quat_from_rot(r: &[[f64; 3]; 3]) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    [sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n]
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
