//! ScanNet++ iPhone frames: `iphone/rgb/<name>` (extracted by the toolkit), the anonymisation
//! mask `iphone/rgb_masks/<stem>.png`, the `iphone/colmap/` model and depth from
//! `iphone/depth.bin` (both encodings, [`crate::formats::depth_bin`]; preferred: it is the
//! source, and its float32 frames are not truncated to millimetres) or else the extracted
//! `iphone/depth/<stem>.png` (uint16 mm).
//!
//! Intrinsics: COLMAP `PINHOLE`/`SIMPLE_PINHOLE`, or `OPENCV`, converted from COLMAP's
//! pixel-edge principal point by `geloc_core::convert::colmap` (the DUSt3R +0.5 px bug is not
//! copied). An `OPENCV` camera whose four distortion coefficients are all 0 is a pinhole and
//! its frames pass through untouched. With non-zero `k1, k2, p1, p2` the frame is undistorted
//! as DUSt3R's `preprocess_scannetpp.py` does it (`getOptimalNewCameraMatrix(alpha = 1,
//! centerPrincipalPoint = True)` + `initUndistortRectifyMap`, [`crate::undistort`]): the
//! delivered K is that pinhole camera (pixel-centre convention), the RGB is resampled
//! bilinearly (0 outside the source image) and re-encoded as PNG, and the depth (after the
//! resize below) and the mask are resampled by nearest neighbour (never interpolated; 0
//! outside the source image). A distortion that is not invertible over the image, or that
//! gives no positive scale, skips the frame (`invalid_distortion`, naming `cameras.*`).
//!
//! **Resolution.** The real iPhone depth is 256 x 192 and the RGB 1920 x 1440. The view keeps
//! the RGB untouched with its own K and the depth is resampled to the RGB size by nearest
//! neighbour with pixel centres aligned: RGB pixel `(u, v)` takes depth pixel
//! `(floor((u + 0.5) Wd / W), floor((v + 0.5) Hd / H))`, which is OpenCV's
//! `INTER_NEAREST_EXACT`, the resize DUSt3R applies to ARKitScenes' 256 x 192 depth (DUSt3R
//! does not use the ScanNet++ iPhone depth at all: it renders the mesh). The depth must have
//! the RGB's aspect ratio (`Wd * H == Hd * W`), otherwise `depth_size_mismatch`. This keeps
//! the view store's contract (depth at the image resolution, K of the image) without
//! inventing depth between samples; the effective depth resolution stays 256 x 192.
//! Depth is zeroed where the mask is below 255 (DUSt3R: `depth[mask < 255] = 0`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use geloc_core::convert::colmap::{opencv_from_colmap, pinhole_intrinsics, world_from_cam};
use geloc_core::{DepthMap, Intrinsics};

use super::dslr::{decode_rgb, encode_png};
use super::NAME;
use crate::adapter::{DepthSource, RawView, SceneRef};
use crate::adapters::common::{apply_mask, load_rgb, read_mask_of_size, Fault};
use crate::formats::colmap::{Camera, CameraModel, Image};
use crate::formats::depth_bin::{read_depth_bin, DEPTH_HEIGHT, DEPTH_WIDTH};
use crate::formats::png16::read_png16;
use crate::limits::Limits;
use crate::undistort::{pinhole_and_map_for_radtan, RadTan, UndistortMap};

/// The `depth.bin` frames of a scene (or why they cannot be read).
pub(crate) type BinFrames = Result<BTreeMap<usize, Vec<f32>>, Fault>;

/// Video frame index of an extracted frame name (`frame_000120` -> 120).
pub fn video_frame_index(stem: &str) -> Option<usize> {
    stem.strip_prefix("frame_").and_then(|d| d.parse().ok())
}

/// Reads the requested video frames of `iphone/depth.bin`, or `None` when there is none.
pub(crate) fn load_depth_bin(idir: &Path, wanted: &[usize], limits: &Limits) -> Option<BinFrames> {
    let p = idir.join("depth.bin");
    if !p.is_file() {
        return None;
    }
    Some(
        read_depth_bin(&p, wanted, limits)
            .map(|b| b.frames.into_iter().map(|(k, (_, d))| (k, d)).collect())
            .map_err(|e| Fault::new(&p, "bad_depth", e)),
    )
}

/// Nearest-neighbour (pixel-centre aligned) resampling of `src` (`sw x sh`) to `w x h`.
pub fn nearest_resize(src: &[f32], (sw, sh): (usize, usize), (w, h): (usize, usize)) -> Vec<f32> {
    let xs: Vec<usize> =
        (0..w).map(|u| (((u as f64 + 0.5) * sw as f64 / w as f64) as usize).min(sw - 1)).collect();
    let mut out = Vec::with_capacity(w * h);
    let mut prev = None;
    for v in 0..h {
        let y = (((v as f64 + 0.5) * sh as f64 / h as f64) as usize).min(sh - 1);
        if prev == Some(y) {
            // The same source row as the row above (upsampling): copy that output row.
            out.extend_from_within((v - 1) * w..v * w);
        } else {
            out.extend(xs.iter().map(|&x| src[y * sw + x]));
        }
        prev = Some(y);
    }
    out
}

/// Per-camera undistortion of the iPhone stream: the delivered pinhole K and the resampling
/// map (None: the camera is already a pinhole).
type CameraPlan = (Intrinsics, Option<UndistortMap>);

/// The pinhole K and undistortion map of COLMAP camera `cam` (model docs).
fn camera_plan(cam: &Camera, cams_file: &Path, limits: &Limits) -> Result<CameraPlan, Fault> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    match (cam.model, cam.params.as_slice()) {
        (CameraModel::OpenCv, [fx, fy, cx, cy, k1, k2, p1, p2]) => {
            let dist = [*k1, *k2, *p1, *p2];
            let pp = opencv_from_colmap(&Intrinsics { fx: *fx, fy: *fy, cx: *cx, cy: *cy });
            if dist.iter().all(|d| *d == 0.0) {
                let k = pinhole_intrinsics("PINHOLE", &cam.params[..4])
                    .map_err(|e| Fault::new(cams_file, "invalid_intrinsics", e))?;
                return Ok((k, None));
            }
            let lens = RadTan { fx: *fx, fy: *fy, cx: pp.cx, cy: pp.cy, k: dist };
            // The map (12 bytes per pixel, checked at 16) is the largest allocation.
            limits
                .array_bytes(&[cam.width, cam.height], 16)
                .map_err(|e| Fault::new(cams_file, "invalid_distortion", e))?;
            let (k, map) = pinhole_and_map_for_radtan(&lens, w, h).map_err(|e| {
                Fault::new(
                    cams_file,
                    "invalid_distortion",
                    format!("{}: camera {}: {e}", cams_file.display(), cam.id),
                )
            })?;
            Ok((k, Some(map)))
        }
        _ => {
            let k = pinhole_intrinsics(cam.model.name(), &cam.params)
                .map_err(|e| Fault::new(cams_file, "invalid_intrinsics", e))?;
            Ok((k, None))
        }
    }
}

/// What a camera plan is a function of: model, size and the parameters' bits.
type CameraKey = (CameraModel, u64, u64, Vec<u64>);

/// The key of `cam`'s plan.
fn camera_key(cam: &Camera) -> CameraKey {
    (cam.model, cam.width, cam.height, cam.params.iter().map(|p| p.to_bits()).collect())
}

/// Reads the iPhone frames of one scene (camera plans cached per camera id, and shared by
/// the ids whose cameras are identical: a model may repeat one camera per frame).
pub(crate) struct IphoneReader<'a> {
    pub scene: &'a SceneRef,
    pub idir: PathBuf,
    pub bin: Option<BinFrames>,
    /// Per camera id, the index of its plan in `built` (or why it has none).
    plans: BTreeMap<u32, Result<usize, Fault>>,
    /// The plans built, with the key of the camera they were built for.
    built: Vec<(CameraKey, CameraPlan)>,
}

impl<'a> IphoneReader<'a> {
    /// A reader of `idir` (`<scene>/iphone`) with the scene's `depth.bin` frames, if any.
    pub fn new(scene: &'a SceneRef, idir: PathBuf, bin: Option<BinFrames>) -> Self {
        Self { scene, idir, bin, plans: BTreeMap::new(), built: Vec::new() }
    }

    /// The plan of `cam` (built once per distinct camera; an identical camera's plan is the
    /// same pure function of its model, size and parameters).
    /// Builds the plan of `cam` unless it exists (before the frames are read in parallel).
    pub fn prepare(&mut self, cam: &Camera, limits: &Limits) {
        if self.plans.contains_key(&cam.id) {
            return;
        }
        let cams_file = self.idir.join("colmap").join("cameras.*");
        let cams_file = cams_file.as_path();
        let key = camera_key(cam);
        let r = match self.built.iter().position(|(k, _)| *k == key) {
            Some(i) => Ok(i),
            None => camera_plan(cam, cams_file, limits).map(|plan| {
                self.built.push((key, plan));
                self.built.len() - 1
            }),
        };
        self.plans.insert(cam.id, r);
    }

    /// The index in `built` of `cam`'s plan, built by [`IphoneReader::prepare`].
    fn plan(&self, cam: &Camera, cams_file: &Path) -> Result<usize, Fault> {
        match self.plans.get(&cam.id) {
            Some(Ok(i)) => Ok(*i),
            Some(Err(f)) => Err(Fault::new(&f.path, f.reason, &f.detail)),
            None => Err(Fault::new(
                cams_file,
                "invalid_intrinsics",
                format!("no plan for camera {}", cam.id),
            )),
        }
    }

    /// The view of iPhone image `im` (file `name`, id `stem`).
    pub fn view(
        &self,
        name: &str,
        stem: &str,
        im: &Image,
        cam: Option<&Camera>,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let idir = self.idir.clone();
        let mdir = idir.join("colmap");
        let img_path = idir.join("rgb").join(name);
        let (rgb, w, h) = load_rgb(&img_path, limits)?;
        let cams_file = mdir.join("cameras.*");
        let cam = cam.ok_or_else(|| {
            Fault::new(&cams_file, "missing_intrinsics", format!("no camera {}", im.camera_id))
        })?;
        if (cam.width, cam.height) != (u64::from(w), u64::from(h)) {
            return Err(Fault::new(
                &cams_file,
                "size_mismatch",
                format!("camera is {}x{}, image is {w}x{h}", cam.width, cam.height),
            ));
        }
        let plan = self.plan(cam, &cams_file)?;
        let Some((_, (k, map))) = self.built.get(plan) else {
            return Err(Fault::new(&cams_file, "invalid_intrinsics", "camera plan missing"));
        };
        let (k, map) = (*k, map.as_ref());
        let pose = world_from_cam(im.qvec, im.tvec)
            .map_err(|e| Fault::new(&mdir.join("images.*"), "invalid_pose", e))?;
        let rgb = match map {
            None => rgb,
            Some(map) => {
                let pixels = decode_rgb(&rgb, w, h, limits)
                    .map_err(|e| Fault::new(&img_path, "bad_image", e))?;
                let und =
                    map.remap_u8(&pixels, 3).map_err(|e| Fault::new(&img_path, "bad_image", e))?;
                encode_png(und, w, h).map_err(|e| Fault::new(&img_path, "bad_image", e))?
            }
        };
        let depth = match raw_depth(&idir, stem, self.bin.as_ref(), limits)? {
            None => None,
            Some((path, dw, dh, data)) => {
                let (wu, hu) = (w as usize, h as usize);
                limits
                    .array_bytes(&[u64::from(w), u64::from(h)], 4)
                    .map_err(|e| Fault::new(&path, "bad_depth", e))?;
                if dw == 0 || dh == 0 || dw * hu != dh * wu {
                    return Err(Fault::new(
                        &path,
                        "depth_size_mismatch",
                        format!("{}: depth is {dw}x{dh}, image is {w}x{h}", path.display()),
                    ));
                }
                let full = if (dw, dh) == (wu, hu) {
                    data
                } else {
                    nearest_resize(&data, (dw, dh), (wu, hu))
                };
                let mpath = idir.join("rgb_masks").join(format!("{stem}.png"));
                let masked = mpath.is_file();
                let full = match map {
                    None => full,
                    // Undistorted and masked in one pass (the mask resampled the same way).
                    Some(map) if masked => {
                        let mask = read_mask_of_size(&mpath, (w, h), "mask_size_mismatch", limits)?;
                        map.remap_nearest_masked(&full, &mask.data)
                            .map_err(|e| Fault::new(&path, "bad_depth", e))?
                    }
                    Some(map) => map
                        .remap_nearest(&full, 0.0)
                        .map_err(|e| Fault::new(&path, "bad_depth", e))?,
                };
                let (mut d, _) = DepthMap::from_f32(wu, hu, full)
                    .map_err(|e| Fault::new(&path, "bad_depth", e))?;
                if masked && map.is_none() {
                    apply_mask(&mut d, &mpath, (w, h), "mask_size_mismatch", |m| m == 255, limits)?;
                }
                Some(d)
            }
        };
        Ok(RawView {
            dataset: NAME,
            scene: self.scene.name.clone(),
            frame_id: stem.to_owned(),
            rgb,
            width: w,
            height: h,
            depth_source: if depth.is_some() { DepthSource::Dataset } else { DepthSource::None },
            depth,
            intrinsics: k,
            world_from_cam: pose,
            metric: true,
            has_depth: true,
            source: img_path,
        })
    }
}

/// A depth frame as stored: file, width, height, metres (row-major).
type StoredDepth = (PathBuf, usize, usize, Vec<f32>);

/// The frame's depth as stored (file, width, height, metres), from `depth.bin` when the scene
/// has one, else from the extracted PNG; `None` when neither exists.
fn raw_depth(
    idir: &Path,
    stem: &str,
    bin: Option<&BinFrames>,
    limits: &Limits,
) -> Result<Option<StoredDepth>, Fault> {
    if let Some(bin) = bin {
        let path = idir.join("depth.bin");
        let frames = bin.as_ref().map_err(|f| Fault::new(&f.path, f.reason, &f.detail))?;
        let idx = video_frame_index(stem).ok_or_else(|| {
            Fault::new(&path, "bad_depth", format!("{stem}: no video frame index in the name"))
        })?;
        let d = frames.get(&idx).ok_or_else(|| {
            Fault::new(&path, "missing_depth", format!("{}: no frame {idx}", path.display()))
        })?;
        return Ok(Some((path, DEPTH_WIDTH, DEPTH_HEIGHT, d.clone())));
    }
    let dpath = idir.join("depth").join(format!("{stem}.png"));
    if !dpath.is_file() {
        return Ok(None);
    }
    let g = read_png16(&dpath, limits).map_err(|e| Fault::new(&dpath, "bad_depth", e))?;
    let data: Vec<f32> = g.data.iter().map(|&v| (f64::from(v) * 1e-3) as f32).collect();
    Ok(Some((dpath, g.width as usize, g.height as usize, data)))
}
