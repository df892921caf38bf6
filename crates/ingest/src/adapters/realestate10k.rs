//! RealEstate10K: camera files plus frames the user extracted from the YouTube videos.
//!
//! Accepted layout (frame naming documented here, and only this one is read):
//!
//! ```text
//! <root>/<split>/<clip_id>.txt                                  camera files (any split name)
//! <root>/frames/<split>/<clip_id>/<timestamp_us>.{jpg,jpeg,png}  frames at those timestamps
//! ```
//!
//! `timestamp_us` is the first number of the camera line, written without padding. Views carry
//! no depth (`has_depth = false`) and are not metric. Intrinsics are de-normalised for the
//! actual frame size and poses inverted from world-to-camera by `geloc_core::convert`
//! (this file does no convention arithmetic). A frame without an image, or with an
//! unreadable image or invalid camera, is reported as a [`Skip`], not an error.

use std::path::{Path, PathBuf};

use geloc_core::convert::extrinsics::{world_from_cam_row_major_3x4, PoseDirection};
use geloc_core::convert::re10k::intrinsics;

use crate::adapter::{
    Adapter, AdapterError, DepthSource, RawView, RgbImage, SceneItem, SceneRef, Sink, Skip,
};
use crate::error::Format;
use crate::formats::image_size::image_dimensions;
use crate::formats::re10k::read_re10k;
use crate::limits::{read_file, Limits};

/// The RealEstate10K adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealEstate10K;

const NAME: &str = "realestate10k";
const FRAME_EXTS: [&str; 3] = ["jpg", "jpeg", "png"];

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, AdapterError> {
    let io = |source| AdapterError::Io { path: dir.to_path_buf(), source };
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        v.push(e.map_err(io)?.path());
    }
    v.sort();
    Ok(v)
}

fn skip(
    scene: &str,
    frame: &str,
    path: PathBuf,
    reason: &'static str,
    detail: String,
) -> SceneItem {
    SceneItem::Skipped(Skip {
        scene: scene.to_owned(),
        frame_id: Some(frame.to_owned()),
        path,
        reason,
        detail,
    })
}

impl Adapter for RealEstate10K {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "RealEstate10K camera files + extracted frames (no depth, not metric)"
    }

    fn metric(&self) -> bool {
        false
    }

    fn has_depth(&self) -> bool {
        false
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        let incompatible = |reason: String| AdapterError::Incompatible {
            dataset: NAME,
            root: root.to_path_buf(),
            reason,
        };
        if !root.is_dir() {
            return Err(incompatible("not a directory".into()));
        }
        let mut scenes = Vec::new();
        for split in sorted_entries(root)? {
            let Some(split_name) = split.file_name().and_then(|s| s.to_str()) else { continue };
            if !split.is_dir() || split_name == "frames" {
                continue;
            }
            for f in sorted_entries(&split)? {
                if f.extension().is_some_and(|e| e == "txt") && f.is_file() {
                    if let Some(clip) = f.file_stem().and_then(|s| s.to_str()) {
                        scenes.push(SceneRef {
                            dataset: NAME,
                            name: format!("{split_name}/{clip}"),
                            root: root.to_path_buf(),
                        });
                    }
                }
            }
        }
        if scenes.is_empty() {
            return Err(incompatible("no <split>/<clip_id>.txt camera files".into()));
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
        let cam_path = scene.root.join(format!("{}.txt", scene.name));
        if !cam_path.is_file() {
            return Err(AdapterError::Missing {
                path: cam_path,
                what: "RealEstate10K camera file",
            });
        }
        let cams = read_re10k(&cam_path, limits)?;
        let mut frames = cams.frames;
        frames.sort_by_key(|f| f.timestamp_us);
        let frame_dir = scene.root.join("frames").join(&scene.name);
        for fr in frames {
            let frame_id = fr.timestamp_us.to_string();
            let found = FRAME_EXTS
                .iter()
                .map(|e| frame_dir.join(format!("{frame_id}.{e}")))
                .find(|p| p.is_file());
            let item = match found {
                None => skip(
                    &scene.name,
                    &frame_id,
                    frame_dir.join(format!("{frame_id}.jpg")),
                    "missing_image",
                    "no extracted frame at this timestamp".into(),
                ),
                Some(path) => self.view(scene, &frame_id, &fr, path, &cam_path, limits),
            };
            if sink(item).is_break() {
                break;
            }
        }
        Ok(())
    }
}

impl RealEstate10K {
    fn view(
        &self,
        scene: &SceneRef,
        frame_id: &str,
        fr: &crate::formats::re10k::Re10kFrame,
        path: PathBuf,
        cam_path: &Path,
        limits: &Limits,
    ) -> SceneItem {
        let bytes = match read_file(&path, Format::Image, limits) {
            Ok(b) => b,
            Err(e) => return skip(&scene.name, frame_id, path, "unreadable_image", e.to_string()),
        };
        let (encoding, width, height) = match image_dimensions(&bytes) {
            Ok(d) => d,
            Err(e) => return skip(&scene.name, frame_id, path, "bad_image", e.to_string()),
        };
        let k = match intrinsics([fr.fx, fr.fy, fr.cx, fr.cy], width as usize, height as usize) {
            Ok(k) => k,
            Err(e) => {
                return skip(
                    &scene.name,
                    frame_id,
                    cam_path.to_path_buf(),
                    "invalid_intrinsics",
                    e.to_string(),
                )
            }
        };
        let mut w2c = [0.0; 12];
        for (i, v) in fr.cam_from_world.iter().flatten().enumerate() {
            w2c[i] = *v;
        }
        let pose = match world_from_cam_row_major_3x4(PoseDirection::WorldToCam, &w2c) {
            Ok(p) => p,
            Err(e) => {
                return skip(
                    &scene.name,
                    frame_id,
                    cam_path.to_path_buf(),
                    "invalid_pose",
                    e.to_string(),
                )
            }
        };
        SceneItem::View(Box::new(RawView {
            dataset: NAME,
            scene: scene.name.clone(),
            frame_id: frame_id.to_owned(),
            rgb: RgbImage { bytes, encoding },
            width,
            height,
            depth: None,
            depth_source: DepthSource::None,
            intrinsics: k,
            world_from_cam: pose,
            metric: false,
            has_depth: false,
            source: path,
        }))
    }
}
