//! ScanNet++ iPhone frames: `iphone/rgb/<name>` (extracted by the toolkit), the anonymisation
//! mask `iphone/rgb_masks/<stem>.png`, the `iphone/colmap/` model and depth from
//! `iphone/depth.bin` (both encodings, [`crate::formats::depth_bin`]; preferred: it is the
//! source, and its float32 frames are not truncated to millimetres) or else the extracted
//! `iphone/depth/<stem>.png` (uint16 mm).
//!
//! Intrinsics: COLMAP `PINHOLE`/`SIMPLE_PINHOLE`, or `OPENCV` whose four distortion
//! coefficients are all 0, converted from COLMAP's pixel-edge principal point by
//! `geloc_core::convert::colmap` (the DUSt3R +0.5 px bug is not copied). `OPENCV` with
//! non-zero distortion is skipped (`distorted_camera`: the iPhone undistortion DUSt3R does,
//! `getOptimalNewCameraMatrix(alpha = 1)`, is not implemented).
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

use geloc_core::convert::colmap::{pinhole_intrinsics, world_from_cam};
use geloc_core::DepthMap;

use super::NAME;
use crate::adapter::{DepthSource, RawView, SceneRef};
use crate::adapters::common::{apply_mask, load_rgb, Fault};
use crate::formats::colmap::{Camera, CameraModel, Image};
use crate::formats::depth_bin::{read_depth_bin, DEPTH_HEIGHT, DEPTH_WIDTH};
use crate::formats::png16::read_png16;
use crate::limits::Limits;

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
    for v in 0..h {
        let y = (((v as f64 + 0.5) * sh as f64 / h as f64) as usize).min(sh - 1);
        out.extend(xs.iter().map(|&x| src[y * sw + x]));
    }
    out
}

/// The view of iPhone image `im` (file `name`, id `stem`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn iphone_view(
    scene: &SceneRef,
    idir: &Path,
    name: &str,
    stem: &str,
    im: &Image,
    cam: Option<&Camera>,
    bin: Option<&BinFrames>,
    limits: &Limits,
) -> Result<RawView, Fault> {
    let mdir = idir.join("colmap");
    let img_path = idir.join("rgb").join(name);
    let (rgb, w, h) = load_rgb(&img_path, limits)?;
    let cams_file = mdir.join("cameras.*");
    let cam = cam.ok_or_else(|| {
        Fault::new(&cams_file, "missing_intrinsics", format!("no camera {}", im.camera_id))
    })?;
    let (model, params): (&str, &[f64]) = match (cam.model, cam.params.as_slice()) {
        (CameraModel::OpenCv, [_, _, _, _, dist @ ..]) => {
            if dist.iter().any(|d| *d != 0.0) {
                return Err(Fault::new(
                    &cams_file,
                    "distorted_camera",
                    format!("OPENCV distortion {dist:?}: undistortion is not implemented"),
                ));
            }
            ("PINHOLE", &cam.params[..4])
        }
        _ => (cam.model.name(), &cam.params),
    };
    let k = pinhole_intrinsics(model, params)
        .map_err(|e| Fault::new(&cams_file, "invalid_intrinsics", e))?;
    if (cam.width, cam.height) != (u64::from(w), u64::from(h)) {
        return Err(Fault::new(
            &cams_file,
            "size_mismatch",
            format!("camera is {}x{}, image is {w}x{h}", cam.width, cam.height),
        ));
    }
    let pose = world_from_cam(im.qvec, im.tvec)
        .map_err(|e| Fault::new(&mdir.join("images.*"), "invalid_pose", e))?;
    let depth = match raw_depth(idir, stem, bin, limits)? {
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
            let full =
                if (dw, dh) == (wu, hu) { data } else { nearest_resize(&data, (dw, dh), (wu, hu)) };
            let (mut d, _) =
                DepthMap::from_f32(wu, hu, full).map_err(|e| Fault::new(&path, "bad_depth", e))?;
            let mpath = idir.join("rgb_masks").join(format!("{stem}.png"));
            if mpath.is_file() {
                apply_mask(&mut d, &mpath, (w, h), "mask_size_mismatch", |m| m == 255, limits)?;
            }
            Some(d)
        }
    };
    Ok(RawView {
        dataset: NAME,
        scene: scene.name.clone(),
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
