//! Waymo Open Dataset v1 (perception): `<root>/[<split>/]<segment>.tfrecord`, one segment =
//! one scene, one view per `CameraImage` (datasets.md §5.1).
//!
//! Every record's masked CRC32C (length and data) is validated by
//! [`crate::formats::tfrecord`]; a bad record, a truncated file or an undecodable `Frame`
//! fails the scene with an error naming the file and the record. Scene ids are the file's
//! path under the root without `.tfrecord` (`training/segment-…_with_camera_labels`), frame
//! ids DUSt3R's `{record:05}_{camera name number}` (`00000_1` = FRONT of the first frame).
//!
//! Per view: `K` from `CameraCalibration.intrinsic` with Waymo's pixel-edge principal point
//! moved to geloc's pixel-centre convention (`c - 0.5`,
//! [`geloc_core::convert::waymo::intrinsics`]); `world_from_cam = CameraImage.pose ·
//! extrinsic · A⁻¹` (the vehicle pose *at the image's own timestamp*, not `Frame.pose`;
//! `A` = Waymo camera axes x forward / y left / z up → OpenCV,
//! [`geloc_core::convert::waymo::world_from_cam`]). Metric.
//!
//! **Lens distortion.** The view store holds a pinhole `K` only (no distortion field), and
//! every later stage (stride-8 unprojection, correspondences, PnP) assumes a pinhole. So a
//! camera with non-zero `[k1, k2, p1, p2, k3]` has its JPEG decoded, *undistorted* to the
//! pinhole model of its own `fx, fy, cx, cy` at the same size, and re-encoded (JPEG quality
//! [`UNDISTORTED_JPEG_QUALITY`]); the lidar depth is projected with that pinhole, so image,
//! depth and `K` agree (DUSt3R instead keeps the distorted image with a pinhole `K`,
//! datasets.md §5.5). A camera without distortion keeps its JPEG bytes untouched (after a
//! full decode that validates them).
//!
//! **Rolling shutter.** Waymo cameras read out column by column (tens of ms); the store
//! holds one pose per image, so each image is treated as global-shutter at
//! `CameraImage.pose` (`pose_timestamp`, the middle of the exposure). Depth is projected
//! with that same pose, so depth and pose are consistent; the image content of the first
//! and last columns is displaced from that model by the ego motion during half a read-out
//! (`speed x (camera_readout_done_time - camera_trigger_time) / 2`, ~0.2 m at 10 m/s). The
//! lidar's own rolling sweep *is* compensated: TOP points are placed with the per-pixel
//! pose image (see [`crate::formats::waymo_lidar`]).
//!
//! **Depth.** First-return points of every lidar, in the world frame, projected into each
//! camera with a z-buffer (nearest wins) — sparse, 0 = invalid. A frame whose lasers carry
//! no range image (e.g. the real sample file) yields views without depth (`depth = None`,
//! stored as `has_depth = 0`); a malformed range image turns that frame's views into skips
//! (`bad_range_image`). Lidar points occluded from the camera but seen from the roof (the
//! lidar–camera parallax) are removed when they lie behind the lidar's own surface
//! reconstructed from neighbouring returns ([`crate::formats::waymo_camera::remove_hidden`],
//! computed by its exact fast path [`crate::formats::waymo_camera::remove_hidden_points`]);
//! occluders too thin to form a surface patch are not caught. The range images' `camera_projection` channels are
//! not used: they hold integer pixels of the *distorted*, rolling-shutter image, while the
//! delivered image is the undistorted pinhole one.

use std::path::{Path, PathBuf};

use geloc_core::convert::waymo::{intrinsics as waymo_intrinsics, world_from_cam, Distortion};
use geloc_core::{DepthMap, Intrinsics};

use crate::adapter::{
    Adapter, AdapterError, DepthSource, RawView, RgbImage, SceneItem, SceneRef, Sink, Skip,
};
use crate::adapters::common::ScratchPool;
use crate::error::{guarded, ErrorKind, Format, FormatError};
use crate::formats::image_size::{image_dimensions, ImageEncoding};
use crate::formats::tfrecord::TfRecordReader;
use crate::formats::waymo_camera::{
    depth_from_projection, is_distorted, project_points_into, remove_hidden_points, undistort_map,
    undistort_with, CameraProjection, HiddenScratch,
};
use crate::formats::waymo_lidar::{frame_points_into, LidarPoints};
use crate::formats::waymo_proto::{decode_frame, CameraImage, Context, Frame, Transform};
use crate::limits::Limits;
use crate::store::rgb::{decode_rgb8, encode_jpeg};
use crate::store::RgbEncoding;
use crate::undistort::UndistortMap;

/// The Waymo adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct Waymo;

const NAME: &str = "waymo";
/// JPEG quality of undistorted images.
pub const UNDISTORTED_JPEG_QUALITY: u8 = 95;
const EXT: &str = "tfrecord";

fn tfrecords(dir: &Path) -> Result<Vec<PathBuf>, AdapterError> {
    let io = |source| AdapterError::Io { path: dir.to_path_buf(), source };
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        v.push(e.map_err(io)?.path());
    }
    v.sort();
    Ok(v)
}

fn scene_of(root: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(root).ok()?.to_str()?;
    rel.strip_suffix(".tfrecord").map(|s| s.replace('\\', "/"))
}

impl Adapter for Waymo {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "Waymo Open v1 segment TFRecords: 5 cameras (undistorted), lidar depth by z-buffer (metric)"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        if !root.is_dir() {
            return Err(AdapterError::Incompatible {
                dataset: NAME,
                root: root.to_path_buf(),
                reason: "not a directory".into(),
            });
        }
        let mut files = Vec::new();
        for p in tfrecords(root)? {
            if p.is_dir() {
                files.extend(
                    tfrecords(&p)?
                        .into_iter()
                        .filter(|f| f.is_file() && f.extension().is_some_and(|e| e == EXT)),
                );
            } else if p.extension().is_some_and(|e| e == EXT) {
                files.push(p);
            }
        }
        let mut scenes: Vec<SceneRef> = files
            .iter()
            .filter_map(|f| scene_of(root, f))
            .map(|name| SceneRef { dataset: NAME, name, root: root.to_path_buf() })
            .collect();
        if scenes.is_empty() {
            return Err(AdapterError::Incompatible {
                dataset: NAME,
                root: root.to_path_buf(),
                reason: "no *.tfrecord files (directly or one directory down)".into(),
            });
        }
        scenes.sort();
        Ok(scenes)
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let path = scene.root.join(format!("{}.{EXT}", scene.name));
        if !path.is_file() {
            return Err(AdapterError::Missing { path, what: "Waymo segment .tfrecord" });
        }
        let mut context: Option<Context> = None;
        let mut maps = MapCache::default();
        let scratch: ScratchPool<Scratch> = ScratchPool::default();
        let seg = Segment { scene, path: &path, limits };
        let mut records = TfRecordReader::open(&path, limits)?.enumerate();
        // A frame decoded but left for the next batch (its cameras would overflow the maps).
        let mut carry: Option<SegmentFrame> = None;
        let batch_len = crate::adapter::batch_len();
        let mut failed: Option<AdapterError> = None;
        loop {
            // A batch of frames, decoded in record order (the calibration carried forward),
            // whose cameras need at most MAX_MAPS undistortion maps.
            let mut batch: Vec<SegmentFrame> = Vec::new();
            let mut keys: Vec<MapKey> = Vec::new();
            while batch.len() < batch_len && failed.is_none() {
                let f = match carry.take() {
                    Some(f) => f,
                    None => match records.next() {
                        None => break,
                        Some((index, record)) => {
                            let decoded = record.map_err(AdapterError::from).and_then(|r| {
                                // (A panic while decoding is this record's error, so the
                                // frames before it are still delivered.)
                                guarded("Waymo Frame proto", || decode_frame(&r)).map_err(|k| {
                                    AdapterError::from(FormatError::new(
                                        &path,
                                        Format::WaymoProto,
                                        ErrorKind::Invalid(format!("record {index}: Frame: {k}")),
                                    ))
                                })
                            });
                            let frame = match decoded {
                                Ok(f) => f,
                                Err(e) => {
                                    // The frames before the bad record are delivered first,
                                    // whatever the batch size.
                                    failed = Some(e);
                                    break;
                                }
                            };
                            if let Some(c) = &frame.context {
                                if !c.camera_calibrations.is_empty() || context.is_none() {
                                    context = Some(c.clone());
                                }
                            }
                            let ctx = context.clone().unwrap_or_default();
                            SegmentFrame { index, frame, ctx }
                        }
                    },
                };
                let mut with = keys.clone();
                for key in map_keys(&f, limits) {
                    if !with.contains(&key) {
                        with.push(key);
                    }
                }
                if !batch.is_empty() && with.len() > MAX_MAPS {
                    carry = Some(f);
                    break;
                }
                keys = with;
                batch.push(f);
            }
            if batch.is_empty() {
                break;
            }
            maps.build(&keys);
            let maps = &maps;
            let flow = sink.send_parallel(batch, |f| {
                scratch.with(|s| read_frame(&seg, f.index, &f.frame, &f.ctx, maps, s))
            });
            if flow.is_break() || failed.is_some() {
                break;
            }
        }
        failed.map_or(Ok(()), Err)
    }
}

/// A decoded record of a segment and the calibration in force for it.
struct SegmentFrame {
    index: usize,
    frame: Frame,
    ctx: Context,
}

/// What every frame of a segment shares.
struct Segment<'a> {
    scene: &'a SceneRef,
    path: &'a Path,
    limits: &'a Limits,
}

struct FrameCtx<'a> {
    scene: &'a SceneRef,
    path: &'a Path,
    lidar: Result<&'a LidarPoints, String>,
    limits: &'a Limits,
}

/// Buffers reused across a segment's frames and views (sizes follow the inputs).
#[derive(Default)]
struct Scratch {
    /// The frame's lidar points (refilled per frame).
    lidar: LidarPoints,
    views: ViewScratch,
}

/// The per-camera part of [`Scratch`].
#[derive(Default)]
struct ViewScratch {
    proj: CameraProjection,
    hidden: HiddenScratch,
}

/// Most undistortion maps held at once (a segment has five cameras with fixed intrinsics;
/// a batch of frames whose calibrations change more often is cut short).
const MAX_MAPS: usize = 8;

/// What an undistortion map is a function of: the camera's name, its intrinsics' and
/// distortion's bit patterns, and the image size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct MapKey {
    bits: [u64; 11],
}

impl MapKey {
    fn new(cam: i32, k: &Intrinsics, dist: &Distortion, w: usize, h: usize) -> Self {
        let mut bits = [0u64; 11];
        let vals = [k.fx, k.fy, k.cx, k.cy, dist[0], dist[1], dist[2], dist[3], dist[4]];
        for (o, v) in bits.iter_mut().zip(vals) {
            *o = v.to_bits();
        }
        bits[9] = (w as u64) << 32 | h as u64;
        bits[10] = u64::from(cam as u32);
        MapKey { bits }
    }

    fn intrinsics(&self) -> (Intrinsics, Distortion, usize, usize) {
        let f = |i: usize| f64::from_bits(self.bits[i]);
        let k = Intrinsics { fx: f(0), fy: f(1), cx: f(2), cy: f(3) };
        let (w, h) = ((self.bits[9] >> 32) as usize, (self.bits[9] & 0xffff_ffff) as usize);
        (k, [f(4), f(5), f(6), f(7), f(8)], w, h)
    }
}

/// The undistortion maps of a segment's cameras, built once per camera instead of once per
/// image: before each batch of frames, [`MapCache::build`] makes the batch's maps (in
/// parallel) and drops the others; the frames then only look them up.
#[derive(Default)]
struct MapCache {
    maps: Vec<(MapKey, UndistortMap)>,
}

impl MapCache {
    /// Exactly the maps of `keys` (those already held are kept).
    fn build(&mut self, keys: &[MapKey]) {
        use rayon::prelude::*;
        self.maps.retain(|(k, _)| keys.contains(k));
        let missing: Vec<MapKey> =
            keys.iter().filter(|k| !self.maps.iter().any(|(h, _)| h == *k)).copied().collect();
        let built: Vec<(MapKey, UndistortMap)> = missing
            .into_par_iter()
            .with_max_len(1)
            .map(|key| {
                let (k, dist, w, h) = key.intrinsics();
                (key, undistort_map(&k, &dist, w, h))
            })
            .collect();
        self.maps.extend(built);
    }

    fn get(&self, key: &MapKey) -> Option<&UndistortMap> {
        self.maps.iter().find(|(k, _)| k == key).map(|(_, m)| m)
    }
}

/// The map keys the distorted images of `f` need (images whose calibration or JPEG header
/// is unusable need none: [`camera_view`] reports them).
fn map_keys(f: &SegmentFrame, limits: &Limits) -> Vec<MapKey> {
    let max_pixels = limits.max_array_bytes / 3;
    f.frame
        .images
        .iter()
        .filter_map(|img| {
            let cam = img.name.unwrap_or(0);
            let cal = f.ctx.camera_calibrations.iter().find(|c| c.name == Some(cam))?;
            let (k, dist) = waymo_intrinsics(&cal.intrinsic).ok()?;
            if !is_distorted(&dist) || !dist.iter().all(|d| d.is_finite()) {
                return None;
            }
            let (_, w, h) = image_dimensions(img.image.as_deref()?).ok()?;
            if w == 0 || h == 0 || u64::from(w) * u64::from(h) > max_pixels {
                return None;
            }
            Some(MapKey::new(cam, &k, &dist, w as usize, h as usize))
        })
        .collect()
}

/// The views (or skips) of one frame, cameras in name order.
fn read_frame(
    seg: &Segment<'_>,
    index: usize,
    frame: &Frame,
    ctx: &Context,
    maps: &MapCache,
    scratch: &mut Scratch,
) -> Vec<SceneItem> {
    let Scratch { lidar: points, views } = scratch;
    // (A panic here or in a camera's view is that frame's or view's skip: an adapter bug,
    // reported, and independent of how frames were batched.)
    let points_ok = guarded("Waymo range images", || {
        frame_points_into(points, frame, &ctx.laser_calibrations, seg.limits)
    });
    let lidar = points_ok.map(|()| &*points).map_err(|e| format!("record {index}: {e}"));
    let fc = FrameCtx { scene: seg.scene, path: seg.path, lidar, limits: seg.limits };
    let mut images: Vec<&CameraImage> = frame.images.iter().collect();
    images.sort_by_key(|i| i.name.unwrap_or(0));
    images
        .into_iter()
        .map(|img| {
            let cam = img.name.unwrap_or(0);
            let frame_id = format!("{index:05}_{cam}");
            let view = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                camera_view(&fc, &frame_id, img, ctx, maps, views)
            }))
            .unwrap_or_else(|_| Err(("frame_adapter_panic", "reading this view panicked".into())));
            match view {
                Ok(v) => SceneItem::View(Box::new(v)),
                Err((reason, detail)) => SceneItem::Skipped(Skip {
                    scene: fc.scene.name.clone(),
                    frame_id: Some(frame_id),
                    path: fc.path.to_path_buf(),
                    reason,
                    detail: format!("record {index}: {detail}"),
                }),
            }
        })
        .collect()
}

/// The size of a JPEG stored untouched, from its header: it must be a JPEG of at most
/// `max_pixels` non-zero pixels that ends with its EOI marker (up to 64 bytes of padding).
fn stored_jpeg_size(bytes: &[u8], max_pixels: u64) -> Result<(u32, u32), String> {
    let (enc, w, h) = image_dimensions(bytes).map_err(|e| e.to_string())?;
    if enc != ImageEncoding::Jpeg {
        return Err(format!("{enc:?} data, not JPEG"));
    }
    let pixels = u64::from(w) * u64::from(h);
    if pixels == 0 || pixels > max_pixels {
        return Err(format!("{w}x{h} pixels: empty or above the limit {max_pixels}"));
    }
    if !bytes.windows(2).rev().take(64).any(|m| m == [0xff, 0xd9]) {
        return Err("truncated (EOI marker missing)".into());
    }
    Ok((w, h))
}

fn matrix16(t: Option<&Transform>) -> Option<[f64; 16]> {
    <[f64; 16]>::try_from(t?.transform.as_slice()).ok()
}

type Fault = (&'static str, String);

fn camera_view(
    fc: &FrameCtx<'_>,
    frame_id: &str,
    img: &CameraImage,
    ctx: &Context,
    maps: &MapCache,
    scratch: &mut ViewScratch,
) -> Result<RawView, Fault> {
    let cam = img.name.unwrap_or(0);
    let cal = ctx
        .camera_calibrations
        .iter()
        .find(|c| c.name == Some(cam))
        .ok_or(("missing_intrinsics", format!("no CameraCalibration for camera {cam}")))?;
    let (k, dist) = waymo_intrinsics(&cal.intrinsic)
        .map_err(|e| ("invalid_intrinsics", format!("camera {cam}: {e}")))?;
    if !dist.iter().all(|d| d.is_finite()) {
        return Err(("invalid_intrinsics", format!("camera {cam}: non-finite distortion")));
    }
    let ext = matrix16(cal.extrinsic.as_ref())
        .ok_or(("invalid_extrinsic", format!("camera {cam}: extrinsic is not 16 values")))?;
    let v2g = matrix16(img.pose.as_ref())
        .ok_or(("missing_pose", format!("camera {cam}: CameraImage.pose is not 16 values")))?;
    let pose =
        world_from_cam(&ext, &v2g).map_err(|e| ("invalid_pose", format!("camera {cam}: {e}")))?;
    let bytes = img
        .image
        .as_deref()
        .filter(|b| !b.is_empty())
        .ok_or(("missing_image", format!("camera {cam}: no image bytes")))?;
    let max_pixels = fc.limits.max_array_bytes / 3;
    let distorted = is_distorted(&dist);
    // Undistorting needs the pixels; an image stored as it is needs only its size (from the
    // JPEG header) and to be complete, as the other datasets' image files are checked.
    let (rgb, w, h) = if distorted {
        let rgb = decode_rgb8(bytes, RgbEncoding::Jpeg, max_pixels)
            .map_err(|e| ("bad_image", format!("camera {cam}: JPEG: {e}")))?;
        let (w, h) = (rgb.width, rgb.height);
        (Some(rgb), w, h)
    } else {
        let (w, h) = stored_jpeg_size(bytes, max_pixels)
            .map_err(|e| ("bad_image", format!("camera {cam}: JPEG: {e}")))?;
        (None, w, h)
    };
    if let (Some(cw), Some(ch)) = (cal.width, cal.height) {
        if (i64::from(cw), i64::from(ch)) != (i64::from(w), i64::from(h)) {
            return Err((
                "image_size_mismatch",
                format!("camera {cam}: image is {w}x{h}, calibration says {cw}x{ch}"),
            ));
        }
    }
    let rgb_bytes = match &rgb {
        Some(rgb) => {
            let key = MapKey::new(cam, &k, &dist, w as usize, h as usize);
            let map = maps
                .get(&key)
                .ok_or(("bad_image", format!("camera {cam}: JPEG size differs from its header")))?;
            let und = undistort_with(rgb, map)
                .ok_or(("bad_image", format!("camera {cam}: decoded size differs")))?;
            encode_jpeg(&und, UNDISTORTED_JPEG_QUALITY)
                .map_err(|e| ("bad_image", format!("camera {cam}: re-encoding: {e}")))?
        }
        None => bytes.to_vec(),
    };
    let lidar = *fc.lidar.as_ref().map_err(|e| ("bad_range_image", e.clone()))?;
    let depth: Option<DepthMap> = if lidar.points.is_empty() {
        None
    } else {
        let (w, h) = (w as usize, h as usize);
        // One projection of the points per camera, shared by the depth and the surface.
        let proj = &mut scratch.proj;
        project_points_into(proj, &lidar.points, &pose, &k, w, h);
        let (mut d, _) = depth_from_projection(proj);
        remove_hidden_points(&mut d, lidar, proj, &mut scratch.hidden);
        Some(d)
    };
    Ok(RawView {
        dataset: NAME,
        scene: fc.scene.name.clone(),
        frame_id: frame_id.to_owned(),
        rgb: RgbImage { bytes: rgb_bytes, encoding: ImageEncoding::Jpeg },
        width: w,
        height: h,
        depth_source: if depth.is_some() { DepthSource::Dataset } else { DepthSource::None },
        has_depth: depth.is_some(),
        depth,
        intrinsics: k,
        world_from_cam: pose,
        metric: true,
        source: fc.path.to_path_buf(),
    })
}
