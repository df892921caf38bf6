//! MegaDepth: `<root>/<scene>/dense<k>/{imgs/<name>.jpg, depths/<stem>.h5}` (MegaDepth_v1)
//! with the *undistorted* COLMAP model of those images (datasets.md §4.1, §4.5).
//!
//! Model directory, first found: `<root>/<scene>/dense<k>/sparse/` (COLMAP
//! `image_undistorter` output, text or binary), then D2-Net's
//! `<root>/Undistorted_SfM/<scene>/sparse-txt/` (for `dense0`). Only undistorted pinhole
//! cameras are accepted (`PINHOLE`, `SIMPLE_PINHOLE`): this fixes DUSt3R's bug of feeding the
//! distorted `SIMPLE_RADIAL` SfM camera through `getOptimalNewCameraMatrix` (and D2-Net's of
//! scaling the distorted camera by the size ratio); a distorted model is a frame skip naming
//! `cameras.*`. COLMAP's pixel-edge principal point is converted by
//! `geloc_core::convert::colmap`; a camera whose size differs from its `imgs/` image is
//! rescaled to the image (pixel-edge scaling).
//!
//! Scenes are `<scene>/dense<k>`, frames the model's images sorted by name, with the file
//! stem as id. Depth: `depths/<stem>.h5` dataset `depth` (SfM units, 0 = invalid). A file
//! that is a foreground mask rather than depth (D2-Net's heuristic: smaller than 100 KiB,
//! here scaled by the image area relative to 1600x1200 so that small images are judged
//! fairly, or values that are all 0 or 1) and a missing `.h5` give a view *without* depth;
//! a corrupt `.h5` or one of the wrong size is a skip. Not metric.

use std::path::{Path, PathBuf};

use geloc_core::convert::colmap::{pinhole_intrinsics, world_from_cam};
use geloc_core::DepthMap;

use super::common::{found_scenes, load_rgb, require_dir, scene_ref, send_frames, subdirs, Fault};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::formats::colmap::{read_model, Camera, Image};
use crate::formats::hdf5::read_megadepth_depth;
use crate::limits::Limits;

/// The MegaDepth adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct MegaDepth;

const NAME: &str = "megadepth";

/// D2-Net's threshold: depth `.h5` files below 100 KiB are masks (for ~1600x1200 images).
pub const D2NET_MASK_BYTES: u64 = 100 * 1024;

/// Whether a MegaDepth `.h5` of `file_bytes` holding `values` (`width x height`) is a
/// foreground mask rather than a depth map (see the module docs).
pub fn is_mask_only(file_bytes: u64, width: usize, height: usize, values: &[f32]) -> bool {
    let area_ratio = (width * height) as f64 / (1600.0 * 1200.0);
    let small = (file_bytes as f64) < D2NET_MASK_BYTES as f64 * area_ratio.min(1.0);
    small || values.iter().all(|&v| v == 0.0 || v == 1.0)
}

fn model_dir(root: &Path, scene: &str, dense: &str) -> PathBuf {
    let own = root.join(scene).join(dense).join("sparse");
    if own.is_dir() || dense != "dense0" {
        return own;
    }
    let d2 = root.join("Undistorted_SfM").join(scene).join("sparse-txt");
    if d2.is_dir() {
        d2
    } else {
        own
    }
}

impl Adapter for MegaDepth {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "MegaDepth dense*/imgs + depths/*.h5 with the undistorted COLMAP model (SfM units, not metric)"
    }

    fn metric(&self) -> bool {
        false
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let mut scenes = Vec::new();
        for (scene, dir) in subdirs(root)? {
            for (dense, ddir) in subdirs(&dir)? {
                if dense.starts_with("dense") && ddir.join("imgs").is_dir() {
                    scenes.push(scene_ref(NAME, root, format!("{scene}/{dense}")));
                }
            }
        }
        found_scenes(NAME, root, scenes, "no <scene>/dense<k>/imgs directories")
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let (name, dense) = scene.name.split_once('/').ok_or_else(|| AdapterError::Missing {
            path: scene.root.join(&scene.name),
            what: "MegaDepth scene id of the form <scene>/dense<k>",
        })?;
        let mdir = model_dir(&scene.root, name, dense);
        if !mdir.is_dir() {
            return Err(AdapterError::Missing { path: mdir, what: "undistorted COLMAP model" });
        }
        let model = read_model(&mdir, limits)?;
        let mut images: Vec<&Image> = model.images.values().collect();
        images.sort_by(|a, b| a.name.cmp(&b.name));
        let ddir = scene.root.join(name).join(dense);
        let frames = images.into_iter().map(|im| {
            let stem = Path::new(&im.name).file_stem().and_then(|s| s.to_str());
            (stem.unwrap_or(&im.name).to_owned(), im)
        });
        send_frames(&scene.name, frames, sink, |stem, im| {
            frame_view(scene, &ddir, &mdir, stem, im, model.cameras.get(&im.camera_id), limits)
        });
        Ok(())
    }
}

fn frame_view(
    scene: &SceneRef,
    ddir: &Path,
    mdir: &Path,
    stem: &str,
    im: &Image,
    cam: Option<&Camera>,
    limits: &Limits,
) -> Result<RawView, Fault> {
    let img_path = ddir.join("imgs").join(&im.name);
    let (rgb, w, h) = load_rgb(&img_path, limits)?;
    let cams_file = mdir.join("cameras.*");
    let cam = cam.ok_or_else(|| {
        Fault::new(&cams_file, "missing_intrinsics", format!("no camera {}", im.camera_id))
    })?;
    let mut k = pinhole_intrinsics(cam.model.name(), &cam.params)
        .map_err(|e| Fault::new(&cams_file, "invalid_intrinsics", e))?;
    if (cam.width, cam.height) != (u64::from(w), u64::from(h)) {
        if cam.width == 0 || cam.height == 0 {
            return Err(Fault::new(&cams_file, "invalid_intrinsics", "camera of size 0"));
        }
        k = k.scaled(f64::from(w) / cam.width as f64, f64::from(h) / cam.height as f64);
    }
    let pose = world_from_cam(im.qvec, im.tvec)
        .map_err(|e| Fault::new(&mdir.join("images.*"), "invalid_pose", e))?;
    let dpath = ddir.join("depths").join(format!("{stem}.h5"));
    let depth = if dpath.is_file() {
        let a =
            read_megadepth_depth(&dpath, limits).map_err(|e| Fault::new(&dpath, "bad_depth", e))?;
        if (a.width, a.height) != (w as usize, h as usize) {
            return Err(Fault::new(
                &dpath,
                "depth_size_mismatch",
                format!("depth is {}x{}, image is {w}x{h}", a.width, a.height),
            ));
        }
        let bytes = std::fs::metadata(&dpath).map(|m| m.len()).unwrap_or(0);
        if is_mask_only(bytes, a.width, a.height, &a.data) {
            None
        } else {
            let (d, _) = DepthMap::from_f32(a.width, a.height, a.data)
                .map_err(|e| Fault::new(&dpath, "bad_depth", e))?;
            Some(d)
        }
    } else {
        None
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
        metric: false,
        has_depth: true,
        source: img_path,
    })
}
