//! ARKitScenes after DUSt3R's `preprocess_arkitscenes.py` (datasets.md §3.2, §3.3, §3.5, §6):
//!
//! ```text
//! <root>/{Training,Test}/all_metadata.npz                      all scenes of the split
//! <root>/{Training,Test}/<scene>/scene_metadata.npz            trajectories (N,4,4 c2w of the
//!                                                              upright camera), intrinsics
//!                                                              (N,6: w h fx fy cx cy), images
//!                                                              (N names <video>_<ts>.png)
//! <root>/{Training,Test}/<scene>/vga_wide/<video>_<ts>.jpg     upright RGB (640x480 or 480x640)
//! <root>/{Training,Test}/<scene>/lowres_depth/<video>_<ts>.png uint16 mm, nearest-upsampled
//! ```
//!
//! ReLoc3R's lower-case `train/` and `test/` folders are accepted too. Scenes are
//! `<split>/<scene>`, frames the `images` entries sorted by name, with `<ts>` as id (as the
//! raw reader). Intrinsics are the stored ones: after DUSt3R's 90-degree rotations they keep
//! the unrotated principal point (an error of |W-1-2cx| px, datasets.md §3.5); the processed
//! files do not say which frames were rotated, so this cannot be undone here (read the raw
//! layout for exact intrinsics). Metric.

use std::path::Path;

use super::common::{
    depth_png16, found_scenes, require_dir, scene_ref, send_frames, subdirs, Fault,
};
use super::processed::{camera, read_scene_metadata, FrameFiles};
use crate::adapter::{Adapter, AdapterError, SceneRef, Sink};
use crate::limits::Limits;

const NAME: &str = "arkitscenes";
const META: &str = "scene_metadata.npz";
const SPLITS: [&str; 5] = ["Training", "Validation", "Test", "train", "test"];

/// The DUSt3R-processed ARKitScenes reader.
#[derive(Debug, Clone, Copy, Default)]
pub struct ArkitScenesProcessed;

fn is_scene(dir: &Path) -> bool {
    dir.join(META).is_file() && dir.join("vga_wide").is_dir()
}

/// Whether `root` holds DUSt3R's processed ARKitScenes layout.
pub fn detect(root: &Path) -> bool {
    SPLITS.iter().any(|s| {
        let d = root.join(s);
        d.join("all_metadata.npz").is_file()
            || subdirs(&d).is_ok_and(|v| v.iter().any(|(_, p)| is_scene(p)))
    })
}

impl Adapter for ArkitScenesProcessed {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "ARKitScenes DUSt3R-processed (scene_metadata.npz, vga_wide/*.jpg, lowres_depth/*.png mm; metric)"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let mut scenes = Vec::new();
        for split in SPLITS {
            let d = root.join(split);
            if !d.is_dir() {
                continue;
            }
            for (name, dir) in subdirs(&d)? {
                if is_scene(&dir) {
                    scenes.push(scene_ref(NAME, root, format!("{split}/{name}")));
                }
            }
        }
        found_scenes(NAME, root, scenes, format!("no <split>/<scene>/{META} with vga_wide/"))
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let dir = scene.root.join(&scene.name);
        let npz = dir.join(META);
        let frames = read_scene_metadata(&npz, limits)?.into_iter().map(|(name, cam)| {
            let stem = name.strip_suffix(".png").unwrap_or(&name);
            let ts = stem.split_once('_').map_or(stem, |(_, t)| t).to_owned();
            (ts, (name, cam))
        });
        send_frames(&scene.name, frames, sink, |ts, (name, (kv, pose))| {
            let [w, h, fx, fy, cx, cy]: [f64; 6] = kv.try_into().map_err(|_| {
                Fault::new(
                    &npz,
                    "bad_camera",
                    format!("{}: intrinsics are not [w, h, fx, fy, cx, cy]", npz.display()),
                )
            })?;
            let (k, pose) = camera(&npz, &[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0], &pose)?;
            let stem = name.strip_suffix(".png").unwrap_or(&name);
            let files = FrameFiles {
                dataset: NAME,
                scene,
                frame_id: ts,
                image: dir.join(format!("vga_wide/{stem}.jpg")),
                metric: true,
            };
            let depth = dir.join(format!("lowres_depth/{name}"));
            files.view(k, pose, limits, |(iw, ih)| {
                if (f64::from(iw), f64::from(ih)) != (w, h) {
                    return Err(Fault::new(
                        &npz,
                        "size_mismatch",
                        format!(
                            "{}: {name} is {w}x{h} in the metadata, the image {iw}x{ih}",
                            npz.display()
                        ),
                    ));
                }
                if !depth.is_file() {
                    return Err(Fault::new(&depth, "missing_depth", "depth PNG not found"));
                }
                depth_png16(&depth, (iw, ih), 1e-3, limits)
            })
        });
        Ok(())
    }
}
