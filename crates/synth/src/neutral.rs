//! The neutral on-disk layout of a rendered scene (written by `geloc synth`).
//!
//! ```text
//! DIR/scene.json                 SceneRecord: format, version, rig, seed, size, frame list
//! DIR/rgb/000000.png             8-bit RGB
//! DIR/depth_mm/000000.png        16-bit grayscale z-depth in millimetres, 0 = invalid
//! DIR/depth_exr/000000.exr       single-channel f32 z-depth in metres ("Z"), 0 = invalid
//! DIR/cameras/000000.json        FrameRecord: K (fx fy cx cy and 3x3), world_from_cam (4x4)
//! ```
//!
//! Millimetre PNG: `round(z * 1000)`. Depths whose millimetre value exceeds 65535
//! (z >= 65.5355 m) are written as 0 and counted as `mm_overflow`; positive depths that round
//! to 0 mm (z < 0.5 mm) are written as 0 and counted as `mm_underflow`. The EXR keeps every
//! depth exactly (the f32 values of the render). All encoders run single-threaded with fixed
//! settings and JSON fields are written in declaration order, so the same scene always gives
//! byte-identical files. Poses: camera-to-world, OpenCV axes, 4x4 row-major nested arrays.

use std::fs;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use exr::prelude::{
    AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, ReadChannels,
    ReadLayers, SmallVec, WritableImage,
};
use geloc_core::DepthMap;
use serde::{Deserialize, Serialize};

use crate::{Frame, Scene, SynthError};

/// Value of `format` in scene.json.
pub const NEUTRAL_FORMAT: &str = "geloc-synth-neutral";
/// Version of the layout.
pub const NEUTRAL_VERSION: u32 = 1;
/// Metres per unit of the 16-bit depth PNG.
pub const DEPTH_PNG_SCALE: f64 = 0.001;
/// Channel name of the depth EXR.
pub const EXR_CHANNEL: &str = "Z";

/// A depth map quantised to millimetres.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MmDepth {
    /// Row-major millimetres, 0 = invalid.
    pub data: Vec<u16>,
    /// Valid depths too far for u16 (written as 0).
    pub overflow: usize,
    /// Valid depths that round to 0 mm (written as 0).
    pub underflow: usize,
}

/// Quantise to millimetres as documented in the module docs.
pub fn depth_to_mm(depth: &DepthMap) -> MmDepth {
    let (mut overflow, mut underflow) = (0, 0);
    let data = depth
        .data()
        .iter()
        .map(|&z| {
            if z <= 0.0 {
                return 0;
            }
            let mm = (f64::from(z) / DEPTH_PNG_SCALE).round();
            if mm > f64::from(u16::MAX) {
                overflow += 1;
                0
            } else if mm < 1.0 {
                underflow += 1;
                0
            } else {
                mm as u16
            }
        })
        .collect();
    MmDepth { data, overflow, underflow }
}

fn encode_png(
    w: usize,
    h: usize,
    color: png::ColorType,
    depth: png::BitDepth,
    bytes: &[u8],
    what: &str,
) -> Result<Vec<u8>, SynthError> {
    let err = |e: png::EncodingError| SynthError::Encode {
        what: what.to_string(),
        message: e.to_string(),
    };
    let (w32, h32) = (
        u32::try_from(w).map_err(|_| SynthError::InvalidSpec(format!("width {w} too large")))?,
        u32::try_from(h).map_err(|_| SynthError::InvalidSpec(format!("height {h} too large")))?,
    );
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w32, h32);
    enc.set_color(color);
    enc.set_depth(depth);
    enc.set_compression(png::Compression::Default);
    let mut writer = enc.write_header().map_err(err)?;
    writer.write_image_data(bytes).map_err(err)?;
    writer.finish().map_err(err)?;
    Ok(out)
}

/// Encode row-major RGB8 as PNG.
pub fn encode_rgb_png(width: usize, height: usize, rgb: &[u8]) -> Result<Vec<u8>, SynthError> {
    encode_png(width, height, png::ColorType::Rgb, png::BitDepth::Eight, rgb, "RGB PNG")
}

/// Encode row-major u16 values as a 16-bit grayscale PNG.
pub fn encode_gray16_png(width: usize, height: usize, data: &[u16]) -> Result<Vec<u8>, SynthError> {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    encode_png(
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &bytes,
        "depth PNG",
    )
}

/// Encode a depth map as a single-channel ([`EXR_CHANNEL`]) f32 EXR, lossless ZIP.
pub fn encode_depth_exr(depth: &DepthMap) -> Result<Vec<u8>, SynthError> {
    let channel = AnyChannel::new(EXR_CHANNEL, FlatSamples::F32(depth.data().to_vec()));
    let layer = Layer::new(
        (depth.width(), depth.height()),
        LayerAttributes::named("depth"),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(vec![channel])),
    );
    let mut cursor = Cursor::new(Vec::new());
    Image::from_layer(layer).write().non_parallel().to_buffered(&mut cursor).map_err(|e| {
        SynthError::Encode { what: "depth EXR".to_string(), message: e.to_string() }
    })?;
    Ok(cursor.into_inner())
}

/// Read the [`EXR_CHANNEL`] channel of an EXR file written by [`encode_depth_exr`].
pub fn read_depth_exr(path: &Path) -> Result<DepthMap, SynthError> {
    let err =
        |m: String| SynthError::Encode { what: format!("EXR {}", path.display()), message: m };
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_file(path)
        .map_err(|e| err(e.to_string()))?;
    let layer = &image.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    let channel = layer
        .channel_data
        .list
        .iter()
        .find(|c| c.name.to_string() == EXR_CHANNEL)
        .ok_or_else(|| err(format!("no channel {EXR_CHANNEL:?}")))?;
    let values: Vec<f32> = channel.sample_data.values_as_f32().collect();
    Ok(DepthMap::from_f32(w, h, values)?.0)
}

/// Intrinsics as written to JSON.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntrinsicsRecord {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (pixel-centre convention).
    pub cx: f64,
    /// Principal point y, pixels (pixel-centre convention).
    pub cy: f64,
}

/// Paths of a frame's files, relative to the scene directory.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameFiles {
    /// RGB PNG.
    pub rgb: String,
    /// 16-bit millimetre depth PNG.
    pub depth_mm_png: String,
    /// f32 depth EXR.
    pub depth_exr: String,
}

/// Depth statistics of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthStats {
    /// Pixels with depth > 0.
    pub valid_pixels: usize,
    /// Valid depths written as 0 in the PNG because they exceed 65535 mm.
    pub mm_overflow: usize,
    /// Valid depths written as 0 in the PNG because they round to 0 mm.
    pub mm_underflow: usize,
}

/// cameras/NNNNNN.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// Frame index.
    pub index: usize,
    /// File stem (six digits).
    pub name: String,
    /// Camera name within the rig.
    pub camera: String,
    /// Time step / pair index.
    pub group: usize,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Intrinsics (pixel-centre convention).
    pub intrinsics: IntrinsicsRecord,
    /// The same intrinsics as a 3x3 row-major matrix.
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// Camera-to-world, 4x4 row-major, OpenCV camera axes.
    pub world_from_cam: [[f64; 4]; 4],
    /// Files of the frame.
    pub files: FrameFiles,
    /// Depth statistics.
    pub depth: DepthStats,
}

/// One entry of scene.json's frame list.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameSummary {
    /// File stem.
    pub name: String,
    /// Camera name.
    pub camera: String,
    /// Time step / pair index.
    pub group: usize,
}

/// scene.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneRecord {
    /// Always [`NEUTRAL_FORMAT`].
    pub format: String,
    /// Layout version ([`NEUTRAL_VERSION`]).
    pub version: u32,
    /// Rig name.
    pub rig: String,
    /// Datasets the rig imitates.
    pub imitates: String,
    /// Whether the imitated dataset ships depth (depth is rendered regardless).
    pub dataset_has_depth: bool,
    /// Seed.
    pub seed: u64,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Whether depth holes were cut.
    pub holes: bool,
    /// Metres per unit of the depth PNGs.
    pub depth_png_scale: f64,
    /// Channel name of the depth EXRs.
    pub exr_channel: String,
    /// Conventions in one line.
    pub conventions: String,
    /// Sum of per-frame `mm_overflow`.
    pub mm_overflow_total: usize,
    /// Frames in order.
    pub frames: Vec<FrameSummary>,
}

/// File stem of frame `i`.
pub fn frame_name(i: usize) -> String {
    format!("{i:06}")
}

/// Create `dir` and its subdirectories.
pub fn create_layout(dir: &Path) -> Result<(), SynthError> {
    for sub in ["rgb", "depth_mm", "depth_exr", "cameras"] {
        let p = dir.join(sub);
        fs::create_dir_all(&p).map_err(|source| SynthError::Io { path: p, source })?;
    }
    Ok(())
}

/// Write through `<path>.tmp` and a rename, so a kill never leaves a partial final file.
fn write(path: PathBuf, bytes: &[u8]) -> Result<(), SynthError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    fs::write(&tmp, bytes)
        .and_then(|()| fs::rename(&tmp, &path))
        .map_err(|source| SynthError::Io { path, source })
}

fn json_bytes<T: Serialize>(value: &T) -> Result<Vec<u8>, SynthError> {
    let mut v = serde_json::to_vec_pretty(value)
        .map_err(|e| SynthError::Encode { what: "JSON".to_string(), message: e.to_string() })?;
    v.push(b'\n');
    Ok(v)
}

/// Write a frame's four files under `dir` (created by [`create_layout`]).
pub fn write_frame(dir: &Path, frame: &Frame) -> Result<FrameRecord, SynthError> {
    let name = frame_name(frame.index);
    let files = FrameFiles {
        rgb: format!("rgb/{name}.png"),
        depth_mm_png: format!("depth_mm/{name}.png"),
        depth_exr: format!("depth_exr/{name}.exr"),
    };
    write(dir.join(&files.rgb), &encode_rgb_png(frame.width, frame.height, &frame.rgb)?)?;
    let mm = depth_to_mm(&frame.depth);
    write(dir.join(&files.depth_mm_png), &encode_gray16_png(frame.width, frame.height, &mm.data)?)?;
    write(dir.join(&files.depth_exr), &encode_depth_exr(&frame.depth)?)?;
    let k = frame.intrinsics;
    let m = frame.world_from_cam.matrix4();
    let record = FrameRecord {
        index: frame.index,
        name: name.clone(),
        camera: frame.camera.to_string(),
        group: frame.group,
        width: frame.width,
        height: frame.height,
        intrinsics: IntrinsicsRecord { fx: k.fx, fy: k.fy, cx: k.cx, cy: k.cy },
        k: [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        world_from_cam: std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)])),
        files,
        depth: DepthStats {
            valid_pixels: frame.depth.valid_count(),
            mm_overflow: mm.overflow,
            mm_underflow: mm.underflow,
        },
    };
    write(dir.join(format!("cameras/{name}.json")), &json_bytes(&record)?)?;
    Ok(record)
}

/// Write scene.json from the scene and its frame records (in frame order).
pub fn write_scene_json(
    dir: &Path,
    scene: &Scene,
    records: &[FrameRecord],
) -> Result<SceneRecord, SynthError> {
    let spec = scene.spec();
    let record = SceneRecord {
        format: NEUTRAL_FORMAT.to_string(),
        version: NEUTRAL_VERSION,
        rig: spec.rig.name().to_string(),
        imitates: spec.rig.imitates().to_string(),
        dataset_has_depth: spec.rig.dataset_has_depth(),
        seed: spec.seed,
        width: spec.width,
        height: spec.height,
        holes: spec.holes,
        depth_png_scale: DEPTH_PNG_SCALE,
        exr_channel: EXR_CHANNEL.to_string(),
        conventions: "OpenCV camera axes (x right, y down, z forward); world_from_cam \
                      (X_world = R X_cam + t), world z up, metres; pixel-centre intrinsics \
                      (top-left pixel centre = (0, 0)); z-depth, 0 = invalid"
            .to_string(),
        mm_overflow_total: records.iter().map(|r| r.depth.mm_overflow).sum(),
        frames: records
            .iter()
            .map(|r| FrameSummary {
                name: r.name.clone(),
                camera: r.camera.clone(),
                group: r.group,
            })
            .collect(),
    };
    write(dir.join("scene.json"), &json_bytes(&record)?)?;
    Ok(record)
}
