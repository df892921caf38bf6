//! Helpers shared by the part-1 writers (CO3D, MegaDepth, ARKitScenes, ScanNet++, Waymo):
//! file writing with path-carrying errors, PNG/JPEG encoding, per-scene seeds and the
//! `_geloc_ground_truth/` files the round-trip tests compare against.
//!
//! Nothing here converts camera conventions: each writer does its own forward conversion.

use std::path::{Path, PathBuf};

use geloc_core::{Intrinsics, WorldFromCam};
use serde::Serialize;

use crate::LayoutError;

/// Directory (under the output root) holding the ground truth of every scene.
pub const GROUND_TRUTH_DIR: &str = "_geloc_ground_truth";

/// Creates `dir` and its parents.
pub fn mkdir(dir: &Path) -> Result<(), LayoutError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| LayoutError::Io { path: dir.to_path_buf(), source })
}

/// Writes `bytes` to `path`, creating parent directories.
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), LayoutError> {
    if let Some(p) = path.parent() {
        mkdir(p)?;
    }
    std::fs::write(path, bytes)
        .map_err(|source| LayoutError::Io { path: path.to_path_buf(), source })
}

fn enc_err(what: &'static str) -> impl Fn(png::EncodingError) -> LayoutError {
    move |e| LayoutError::Encode { what, detail: e.to_string() }
}

/// A PNG of `width x height` pixels with `channels` (1 or 3) 8-bit samples, or 1 channel of
/// 16-bit samples when `sixteen` (samples given as native u16, written big-endian).
fn png_bytes(
    width: usize,
    height: usize,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<Vec<u8>, LayoutError> {
    let mut out = Vec::new();
    {
        let w = u32::try_from(width).map_err(|_| LayoutError::InvalidSpec("width".into()))?;
        let h = u32::try_from(height).map_err(|_| LayoutError::InvalidSpec("height".into()))?;
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut wr = enc.write_header().map_err(enc_err("PNG header"))?;
        wr.write_image_data(data).map_err(enc_err("PNG data"))?;
        wr.finish().map_err(enc_err("PNG end"))?;
    }
    Ok(out)
}

/// RGB8 PNG.
pub fn png_rgb(width: usize, height: usize, rgb: &[u8]) -> Result<Vec<u8>, LayoutError> {
    png_bytes(width, height, png::ColorType::Rgb, png::BitDepth::Eight, rgb)
}

/// 8-bit grayscale PNG.
pub fn png_gray8(width: usize, height: usize, v: &[u8]) -> Result<Vec<u8>, LayoutError> {
    png_bytes(width, height, png::ColorType::Grayscale, png::BitDepth::Eight, v)
}

/// 16-bit grayscale PNG (samples big-endian in the file, as PNG requires).
pub fn png_gray16(width: usize, height: usize, v: &[u16]) -> Result<Vec<u8>, LayoutError> {
    let bytes: Vec<u8> = v.iter().flat_map(|s| s.to_be_bytes()).collect();
    png_bytes(width, height, png::ColorType::Grayscale, png::BitDepth::Sixteen, &bytes)
}

/// Baseline JPEG of an RGB8 image.
pub fn jpeg_rgb(
    width: usize,
    height: usize,
    rgb: &[u8],
    quality: u8,
) -> Result<Vec<u8>, LayoutError> {
    let mut out = Vec::new();
    let w = u32::try_from(width).map_err(|_| LayoutError::InvalidSpec("width".into()))?;
    let h = u32::try_from(height).map_err(|_| LayoutError::InvalidSpec("height".into()))?;
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode(rgb, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| LayoutError::Encode { what: "JPEG", detail: e.to_string() })?;
    Ok(out)
}

/// The seed of scene `k` of a spec with seed `seed` (SplitMix64 of the pair).
pub fn scene_seed(seed: u64, k: usize) -> u64 {
    let mut z = seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x1234_5678);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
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
