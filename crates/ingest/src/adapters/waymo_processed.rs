//! Waymo Open after DUSt3R's `preprocess_waymo.py` (datasets.md §5.2, §5.5, §6):
//!
//! ```text
//! <root>/waymo_pairs.npz                          scenes / frames / pairs (optional)
//! <root>/<segment>.tfrecord/{f:05}_{cam}.jpg      RGB, width 512, still distorted
//! <root>/<segment>.tfrecord/{f:05}_{cam}.exr      f32 sparse lidar depth, metres, 0 = none
//! <root>/<segment>.tfrecord/{f:05}_{cam}.npz      intrinsics (3x3), cam2world (4x4, OpenCV),
//!                                                 distortion ([k1, k2, p1, p2, k3], not applied)
//! ```
//!
//! Scenes are the `*.tfrecord` folders (the name keeps the suffix, as DUSt3R writes it);
//! frames the npz files sorted, with `{f:05}_{cam}` as id. The images are distorted and the
//! depth was splatted with DUSt3R's pinhole approximation (last write wins, no z-buffer,
//! datasets.md §5.5): the intrinsics are delivered as stored, a pinhole approximation; the
//! raw TFRecord reader gives exact geometry. Metric.

use std::path::Path;

use super::common::{found_scenes, require_dir, scene_ref, stems_with_suffix, subdirs};
use super::processed::{read_flat_scene, FlatSuffixes};
use crate::adapter::{Adapter, AdapterError, SceneRef, Sink};
use crate::limits::Limits;

const NAME: &str = "waymo";

/// The DUSt3R-processed Waymo reader.
#[derive(Debug, Clone, Copy, Default)]
pub struct WaymoProcessed;

fn is_scene(name: &str, dir: &Path) -> bool {
    name.ends_with(".tfrecord") && stems_with_suffix(dir, ".npz").is_ok_and(|v| !v.is_empty())
}

/// Whether `root` holds DUSt3R's processed Waymo layout.
pub fn detect(root: &Path) -> bool {
    subdirs(root).is_ok_and(|v| v.iter().any(|(n, d)| is_scene(n, d)))
}

impl Adapter for WaymoProcessed {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "Waymo DUSt3R-processed (<segment>.tfrecord/{f}_{cam}.{jpg,exr,npz}; sparse lidar depth, metric)"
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
            .filter(|(n, d)| is_scene(n, d))
            .map(|(n, _)| scene_ref(NAME, root, n))
            .collect();
        found_scenes(NAME, root, scenes, "no <segment>.tfrecord/*.npz folders")
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let suffixes = FlatSuffixes { npz: ".npz", image: ".jpg", exr: ".exr" };
        read_flat_scene(NAME, scene, &suffixes, true, limits, sink)
    }
}
