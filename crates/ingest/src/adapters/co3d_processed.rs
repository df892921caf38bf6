//! CO3Dv2 after DUSt3R's `preprocess_co3d.py` (datasets.md §1.2, §1.5, §6):
//!
//! ```text
//! <root>/selected_seqs_{train,test}.json                   {category: {sequence: [frame, ...]}}
//! <root>/<category>/<sequence>/images/frame{NNNNNN}.jpg    RGB (cropped and rescaled)
//! <root>/<category>/<sequence>/images/frame{NNNNNN}.npz    camera_intrinsics (3x3, pixel-centre),
//!                                                          camera_pose (4x4 camera-to-world),
//!                                                          maximum_depth (scalar)
//! <root>/<category>/<sequence>/depths/frame{NNNNNN}.jpg.geometric.png
//!                                                          uint16 = depth / maximum_depth * 65535
//! ```
//!
//! The depth PNG has the raw release's file name but another encoding: linear, normalised by
//! the frame's `maximum_depth` (a non-finite maximum is taken as 0, as DUSt3R's
//! `nan_to_num` does, so that frame has no valid depth). The layout is detected by
//! `selected_seqs_*.json` at the root or in a category folder ([`detect`]). Scenes are every
//! `<category>/<sequence>` whose `images/` holds npz files (both splits); frames are the npz
//! files, with the six digits of the file name as id. Foreground masks are not applied
//! (DUSt3R's `mask_bg` is a loader option). Not metric.

use std::path::Path;

use super::common::{
    depth_png16, found_scenes, npz_f64s, open_npz, require_dir, scene_ref, send_frames,
    stems_with_suffix, subdirs, Fault,
};
use super::processed::{camera, FrameFiles};
use crate::adapter::{Adapter, AdapterError, RawView, SceneRef, Sink};
use crate::limits::Limits;

const NAME: &str = "co3d";

/// The DUSt3R-processed CO3Dv2 reader.
#[derive(Debug, Clone, Copy, Default)]
pub struct Co3dProcessed;

fn has_selected_seqs(dir: &Path) -> bool {
    ["selected_seqs_train.json", "selected_seqs_test.json"].iter().any(|f| dir.join(f).is_file())
}

/// Whether `root` holds DUSt3R's processed CO3D layout.
pub fn detect(root: &Path) -> bool {
    has_selected_seqs(root)
        || subdirs(root).is_ok_and(|d| d.iter().any(|(_, c)| has_selected_seqs(c)))
}

impl Adapter for Co3dProcessed {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "CO3Dv2 DUSt3R-processed (images/*.jpg + *.npz, depth normalised by maximum_depth)"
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
        for (cat, cdir) in subdirs(root)? {
            for (seq, sdir) in subdirs(&cdir)? {
                let images = sdir.join("images");
                if images.is_dir() && !stems_with_suffix(&images, ".npz")?.is_empty() {
                    scenes.push(scene_ref(NAME, root, format!("{cat}/{seq}")));
                }
            }
        }
        found_scenes(NAME, root, scenes, "no <category>/<sequence>/images/*.npz")
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let dir = scene.root.join(&scene.name);
        let images = dir.join("images");
        if !images.is_dir() {
            return Err(AdapterError::Missing { path: images, what: "CO3D images folder" });
        }
        let frames = stems_with_suffix(&images, ".npz")?.into_iter().map(|stem| {
            let id = stem.strip_prefix("frame").unwrap_or(&stem).to_owned();
            (id, stem)
        });
        send_frames(&scene.name, frames, sink, |id, stem| view(scene, &dir, id, &stem, limits));
        Ok(())
    }
}

fn view(
    scene: &SceneRef,
    dir: &Path,
    id: &str,
    stem: &str,
    limits: &Limits,
) -> Result<RawView, Fault> {
    let npz = dir.join(format!("images/{stem}.npz"));
    let mut z = open_npz(&npz, limits)?;
    let k = npz_f64s::<9>(&mut z, "camera_intrinsics", &npz)?;
    let p = npz_f64s::<16>(&mut z, "camera_pose", &npz)?;
    let [max] = npz_f64s::<1>(&mut z, "maximum_depth", &npz)?;
    let (k, pose) = camera(&npz, &k, &p)?;
    let max = if max.is_finite() && max > 0.0 { max } else { 0.0 };
    let files = FrameFiles {
        dataset: NAME,
        scene,
        frame_id: id,
        image: dir.join(format!("images/{stem}.jpg")),
        metric: false,
    };
    let depth_path = dir.join(format!("depths/{stem}.jpg.geometric.png"));
    files.view(k, pose, limits, |size| {
        if !depth_path.is_file() {
            return Err(Fault::new(&depth_path, "missing_depth", "depth PNG not found"));
        }
        let mut d =
            depth_png16(&depth_path, size, if max > 0.0 { max / 65535.0 } else { 1.0 }, limits)?;
        if max == 0.0 {
            d.data_mut().iter_mut().for_each(|z| *z = 0.0);
        }
        Ok(d)
    })
}
