//! ScanNet++ iPhone data after the toolkit's extraction (`prepare_iphone_data.py`):
//! `<root>/data/<scene_id>/iphone/{rgb/*.jpg, rgb_masks/*.png, depth/*.png, colmap/}`
//! (datasets.md §2.1-2.5).
//!
//! Scenes are the `<scene_id>`s with an `iphone/colmap/` model; frames are the model's
//! images sorted by name (a v2 `iphone/` or `video/` name prefix is stripped), with the file
//! stem as id. Intrinsics: COLMAP `PINHOLE`/`SIMPLE_PINHOLE`, or `OPENCV` whose four
//! distortion coefficients are all 0, converted from COLMAP's pixel-edge principal point by
//! `geloc_core::convert::colmap` (the DUSt3R +0.5 px bug is not copied: DUSt3R stores COLMAP
//! intrinsics and its loader uses them as OpenCV ones). Pose from `images.txt`. Depth:
//! `depth/<stem>.png` in millimetres (0 = invalid), zeroed where the anonymisation mask
//! `rgb_masks/<stem>.png` is below 255 (as DUSt3R does).
//!
//! Not implemented (frame skips with a reason, never silent): cameras with non-zero
//! distortion (`distorted_camera`: undistortion is not implemented), depth whose size differs
//! from the RGB (`depth_size_mismatch`: real iPhone RGB is 1920x1440 and depth 256x192; the
//! resize is not implemented), `depth.bin`, and the DSLR data.

use std::path::Path;

use geloc_core::convert::colmap::{pinhole_intrinsics, world_from_cam};
use geloc_core::DepthMap;

use super::part1_util::{load_rgb, read_mask_png, sorted_subdirs, FrameFault};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneItem, SceneRef, Sink};
use crate::formats::colmap::{read_model, Camera, CameraModel, Image};
use crate::formats::png16::read_png16;
use crate::limits::Limits;

/// The ScanNet++ (iPhone) adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct ScannetPp;

const NAME: &str = "scannetpp";

impl Adapter for ScannetPp {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "ScanNet++ iPhone (extracted rgb/, depth/ mm PNG, rgb_masks/, COLMAP model; metric)"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        let data = root.join("data");
        let mut scenes = Vec::new();
        if data.is_dir() {
            for (sid, dir) in sorted_subdirs(&data)? {
                if dir.join("iphone").join("colmap").is_dir() {
                    scenes.push(SceneRef { dataset: NAME, name: sid, root: root.to_path_buf() });
                }
            }
        }
        if scenes.is_empty() {
            return Err(AdapterError::Incompatible {
                dataset: NAME,
                root: root.to_path_buf(),
                reason: "no data/<scene_id>/iphone/colmap directories".into(),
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
        let idir = scene.root.join("data").join(&scene.name).join("iphone");
        let mdir = idir.join("colmap");
        if !mdir.is_dir() {
            return Err(AdapterError::Missing {
                path: mdir,
                what: "ScanNet++ iPhone COLMAP model",
            });
        }
        let model = read_model(&mdir, limits)?;
        let mut images: Vec<(String, &Image)> = model
            .images
            .values()
            .map(|im| {
                let n = im.name.trim_start_matches("iphone/").trim_start_matches("video/");
                (n.to_owned(), im)
            })
            .collect();
        images.sort_by(|a, b| a.0.cmp(&b.0));
        for (name, im) in images {
            let stem =
                Path::new(&name).file_stem().and_then(|s| s.to_str()).unwrap_or(&name).to_owned();
            let cam = model.cameras.get(&im.camera_id);
            let item = match frame_view(scene, &idir, &mdir, &name, &stem, im, cam, limits) {
                Ok(v) => SceneItem::View(Box::new(v)),
                Err(f) => f.into_item(&scene.name, &stem),
            };
            if sink(item).is_break() {
                break;
            }
        }
        Ok(())
    }
}

#[allow(clippy::too_many_arguments)]
fn frame_view(
    scene: &SceneRef,
    idir: &Path,
    mdir: &Path,
    name: &str,
    stem: &str,
    im: &Image,
    cam: Option<&Camera>,
    limits: &Limits,
) -> Result<RawView, FrameFault> {
    let img_path = idir.join("rgb").join(name);
    let (rgb, w, h) = load_rgb(&img_path, limits)?;
    let cams_file = mdir.join("cameras.*");
    let cam = cam.ok_or_else(|| {
        FrameFault::new(&cams_file, "missing_intrinsics", format!("no camera {}", im.camera_id))
    })?;
    let (model, params): (&str, &[f64]) = match (cam.model, cam.params.as_slice()) {
        (CameraModel::OpenCv, [_, _, _, _, dist @ ..]) => {
            if dist.iter().any(|d| *d != 0.0) {
                return Err(FrameFault::new(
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
        .map_err(|e| FrameFault::new(&cams_file, "invalid_intrinsics", e))?;
    if (cam.width, cam.height) != (u64::from(w), u64::from(h)) {
        return Err(FrameFault::new(
            &cams_file,
            "size_mismatch",
            format!("camera is {}x{}, image is {w}x{h}", cam.width, cam.height),
        ));
    }
    let pose = world_from_cam(im.qvec, im.tvec)
        .map_err(|e| FrameFault::new(&mdir.join("images.*"), "invalid_pose", e))?;
    let dpath = idir.join("depth").join(format!("{stem}.png"));
    let depth = if dpath.is_file() {
        let g = read_png16(&dpath, limits).map_err(|e| FrameFault::new(&dpath, "bad_depth", e))?;
        if (g.width, g.height) != (w, h) {
            return Err(FrameFault::new(
                &dpath,
                "depth_size_mismatch",
                format!(
                    "depth is {}x{}, image is {w}x{h} (resizing not implemented)",
                    g.width, g.height
                ),
            ));
        }
        let mut d = DepthMap::from_u16(w as usize, h as usize, &g.data, 1e-3)
            .map_err(|e| FrameFault::new(&dpath, "bad_depth", e))?;
        let mpath = idir.join("rgb_masks").join(format!("{stem}.png"));
        if mpath.is_file() {
            let m = read_mask_png(&mpath, limits)
                .map_err(|e| FrameFault::new(&mpath, "bad_mask", e))?;
            if (m.width, m.height) != (w, h) {
                return Err(FrameFault::new(
                    &mpath,
                    "mask_size_mismatch",
                    format!("mask is {}x{}, image is {w}x{h}", m.width, m.height),
                ));
            }
            for (z, mv) in d.data_mut().iter_mut().zip(&m.data) {
                if *mv < 255 {
                    *z = 0.0;
                }
            }
        }
        Some(d)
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
        metric: true,
        has_depth: true,
        source: img_path,
    })
}
