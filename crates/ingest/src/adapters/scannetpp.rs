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

use super::common::{
    apply_mask, depth_png16, found_scenes, load_rgb, scene_ref, send_frames, subdirs, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::formats::colmap::{read_model, Camera, CameraModel, Image};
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
            for (sid, dir) in subdirs(&data)? {
                if dir.join("iphone").join("colmap").is_dir() {
                    scenes.push(scene_ref(NAME, root, sid));
                }
            }
        }
        found_scenes(NAME, root, scenes, "no data/<scene_id>/iphone/colmap directories")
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
        let frames = images.into_iter().map(|(name, im)| {
            let stem = Path::new(&name).file_stem().and_then(|s| s.to_str()).map(str::to_owned);
            (stem.unwrap_or_else(|| name.clone()), (name, im))
        });
        send_frames(&scene.name, frames, sink, |stem, (name, im)| {
            let cam = model.cameras.get(&im.camera_id);
            frame_view(scene, &idir, &mdir, &name, stem, im, cam, limits)
        });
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
) -> Result<RawView, Fault> {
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
    let dpath = idir.join("depth").join(format!("{stem}.png"));
    let depth = if dpath.is_file() {
        let mut d = depth_png16(&dpath, (w, h), 1e-3, limits)?;
        let mpath = idir.join("rgb_masks").join(format!("{stem}.png"));
        if mpath.is_file() {
            apply_mask(&mut d, &mpath, (w, h), "mask_size_mismatch", |m| m == 255, limits)?;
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
