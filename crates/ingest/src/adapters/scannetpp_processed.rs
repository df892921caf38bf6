//! ScanNet++ after DUSt3R's `preprocess_scannetpp.py` (datasets.md §2.2, §2.5, §6):
//!
//! ```text
//! <root>/all_metadata.npz                          all scenes (not needed here)
//! <root>/<scene>/scene_metadata.npz                trajectories (N,4,4 camera-to-world),
//!                                                  intrinsics (N,3,3), images (N basenames), pairs
//! <root>/<scene>/images/<basename>.jpg             undistorted RGB
//! <root>/<scene>/depth/<basename>.png              uint16 mm rendered from the mesh, 0 = invalid
//! ```
//!
//! DUSt3R stores the intrinsics in COLMAP's pixel-edge convention (it converts them for
//! pyrender before saving) and its loader uses them as OpenCV pixel-centre ones, so every
//! view is +0.5 px off; this reader subtracts 0.5 from `cx` and `cy` (the fix, not the bug).
//! The layout is detected by a `<scene>/scene_metadata.npz` next to `<scene>/images/`
//! ([`detect`]). Scenes are those folders; frames the `images` entries sorted by basename,
//! with the basename as id. Metric.

use std::path::Path;

use super::common::{
    depth_png16, found_scenes, require_dir, scene_ref, send_frames, subdirs, Fault,
};
use super::processed::{camera, read_scene_metadata, FrameFiles};
use crate::adapter::{Adapter, AdapterError, SceneRef, Sink};
use crate::limits::Limits;

const NAME: &str = "scannetpp";
const META: &str = "scene_metadata.npz";

/// The DUSt3R-processed ScanNet++ reader.
#[derive(Debug, Clone, Copy, Default)]
pub struct ScannetPpProcessed;

fn is_scene(dir: &Path) -> bool {
    dir.join(META).is_file() && dir.join("images").is_dir() && dir.join("depth").is_dir()
}

/// Whether `root` holds DUSt3R's processed ScanNet++ layout.
pub fn detect(root: &Path) -> bool {
    subdirs(root).is_ok_and(|d| d.iter().any(|(_, s)| is_scene(s)))
}

impl Adapter for ScannetPpProcessed {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "ScanNet++ DUSt3R-processed (scene_metadata.npz, images/*.jpg, depth/*.png mm; metric)"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let scenes = subdirs(root)?
            .into_iter()
            .filter(|(_, d)| is_scene(d))
            .map(|(n, _)| scene_ref(NAME, root, n))
            .collect();
        found_scenes(NAME, root, scenes, format!("no <scene>/{META} with images/ and depth/"))
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let dir = scene.root.join(&scene.name);
        let meta = read_scene_metadata(&dir.join(META), limits)?;
        send_frames(&scene.name, meta, sink, |id, (k, pose)| {
            let npz = dir.join(META);
            let k: [f64; 9] = k.try_into().map_err(|_| {
                Fault::new(&npz, "bad_camera", format!("{}: intrinsics are not 3x3", npz.display()))
            })?;
            let (mut k, pose) = camera(&npz, &k, &pose)?;
            // COLMAP pixel-edge -> pixel-centre (DUSt3R's +0.5 px bug, fixed).
            k.cx -= 0.5;
            k.cy -= 0.5;
            let files = FrameFiles {
                dataset: NAME,
                scene,
                frame_id: id,
                image: dir.join(format!("images/{id}.jpg")),
                metric: true,
            };
            let depth = dir.join(format!("depth/{id}.png"));
            files.view(k, pose, limits, |size| {
                if !depth.is_file() {
                    return Err(Fault::new(&depth, "missing_depth", "depth PNG not found"));
                }
                depth_png16(&depth, size, 1e-3, limits)
            })
        });
        Ok(())
    }
}
