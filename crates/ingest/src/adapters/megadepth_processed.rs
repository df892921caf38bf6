//! MegaDepth after DUSt3R's `preprocess_megadepth.py` (datasets.md §4.2, §4.3, §4.5, §6):
//!
//! ```text
//! <root>/all_metadata.npz                     scenes / images / pairs (the pairs file; optional)
//! <root>/<scene>/<k>/<name>.jpg.jpg           RGB (downscaled)
//! <root>/<scene>/<k>/<name>.jpg.exr           f32 depth, SfM units, 0 = invalid
//! <root>/<scene>/<k>/<name>.jpg.npz           intrinsics (3x3 f64, pixel-centre), cam2world (4x4)
//! ```
//!
//! Scenes are `<scene>/<k>` folders holding `*.npz` files; frames the npz files sorted, with
//! `<name>` (the original image stem, as the raw reader) as id. The stored intrinsics are
//! DUSt3R's `getOptimalNewCameraMatrix` approximation of the undistorted camera (datasets.md
//! §4.5); the processed files cannot correct it (read the raw layout with its undistorted
//! COLMAP model for exact intrinsics). Not metric.

use std::path::Path;

use super::common::{found_scenes, require_dir, scene_ref, stems_with_suffix, subdirs};
use super::processed::{read_flat_scene, FlatSuffixes};
use crate::adapter::{Adapter, AdapterError, SceneRef, Sink};
use crate::limits::Limits;

const NAME: &str = "megadepth";

/// The DUSt3R-processed MegaDepth reader.
#[derive(Debug, Clone, Copy, Default)]
pub struct MegaDepthProcessed;

fn is_scene(dir: &Path) -> bool {
    stems_with_suffix(dir, ".jpg.npz").is_ok_and(|v| !v.is_empty())
}

/// Whether `root` holds DUSt3R's processed MegaDepth layout.
pub fn detect(root: &Path) -> bool {
    subdirs(root).is_ok_and(|v| {
        v.iter().any(|(_, s)| subdirs(s).is_ok_and(|k| k.iter().any(|(_, d)| is_scene(d))))
    })
}

impl Adapter for MegaDepthProcessed {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "MegaDepth DUSt3R-processed (<name>.jpg.{jpg,exr,npz}; SfM units, not metric)"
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
        for (scene, sdir) in subdirs(root)? {
            for (k, kdir) in subdirs(&sdir)? {
                if is_scene(&kdir) {
                    scenes.push(scene_ref(NAME, root, format!("{scene}/{k}")));
                }
            }
        }
        found_scenes(NAME, root, scenes, "no <scene>/<k>/*.jpg.npz")
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let suffixes = FlatSuffixes { npz: ".jpg.npz", image: ".jpg.jpg", exr: ".jpg.exr" };
        read_flat_scene(NAME, scene, &suffixes, false, limits, sink)
    }
}
