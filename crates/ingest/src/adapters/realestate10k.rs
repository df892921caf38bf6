//! RealEstate10K: camera files plus frames the user extracted from the YouTube videos.
//!
//! Accepted layout (frame naming documented here, and only this one is read):
//!
//! ```text
//! <root>/<split>/<clip_id>.txt                                  camera files (any split name)
//! <root>/frames/<split>/<clip_id>/<timestamp_us>.{jpg,jpeg,png}  frames at those timestamps
//! ```
//!
//! `timestamp_us` is the first number of the camera line, written without padding (for
//! example `frames/test/0bf152ef84195293/89889800.jpg`); no other naming (frame indices,
//! zero-padded timestamps) is read. Views carry no depth (`has_depth = false`) and are not
//! metric.
//!
//! Optionally a user-supplied depth folder (e.g. predicted depth) is attached
//! ([`RealEstate10K::with_external_depth`]):
//!
//! ```text
//! <depth_root>/<split>/<clip_id>/<timestamp_us>.{npy,exr}   f32 (or f64 / f16) z-depth, H x W
//! ```
//!
//! Such views carry that depth flagged [`DepthSource::External`], `has_depth = true`, and are
//! never metric; a frame whose depth file is missing or unreadable is a [`Skip`] with reason
//! `missing_depth` / `bad_depth` (so a store never mixes views with and without depth). Intrinsics are de-normalised for the
//! actual frame size and poses inverted from world-to-camera by `geloc_core::convert`
//! (this file does no convention arithmetic). A frame without an image, or with an
//! unreadable image or invalid camera, is reported as a [`Skip`], not an error.

use std::path::{Path, PathBuf};

use geloc_core::convert::extrinsics::{world_from_cam_row_major_3x4, PoseDirection};
use geloc_core::convert::re10k::intrinsics;

use super::part2_util::{depth_f32, GROUND_TRUTH_DIR};
use crate::adapter::{
    Adapter, AdapterError, DepthSource, RawView, RgbImage, SceneItem, SceneRef, Sink, Skip,
};
use crate::error::Format;
use crate::formats::exr::read_exr_depth;
use crate::formats::image_size::image_dimensions;
use crate::formats::npy::read_npy;
use crate::formats::re10k::read_re10k;
use crate::limits::{read_file, Limits};

/// The RealEstate10K adapter.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealEstate10K {
    /// Root of a user-supplied depth folder (`<root>/<split>/<clip>/<timestamp_us>.{npy,exr}`).
    pub external_depth: Option<PathBuf>,
}

impl RealEstate10K {
    /// The adapter without depth (the dataset as released).
    pub fn new() -> Self {
        Self::default()
    }

    /// The adapter attaching depth from `depth_root` (flagged external, never metric).
    pub fn with_external_depth(depth_root: impl Into<PathBuf>) -> Self {
        Self { external_depth: Some(depth_root.into()) }
    }
}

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
        self.external_depth.is_some()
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
            if !split.is_dir() || split_name == "frames" || split_name == GROUND_TRUTH_DIR {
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
        let (depth, depth_source) = match &self.external_depth {
            None => (None, DepthSource::None),
            Some(root) => {
                match external_depth(root, &scene.name, frame_id, (width, height), limits) {
                    Ok(d) => (Some(d), DepthSource::External),
                    Err((path, reason, detail)) => {
                        return skip(&scene.name, frame_id, path, reason, detail)
                    }
                }
            }
        };
        let has_depth = depth.is_some();
        SceneItem::View(Box::new(RawView {
            dataset: NAME,
            scene: scene.name.clone(),
            frame_id: frame_id.to_owned(),
            rgb: RgbImage { bytes, encoding },
            width,
            height,
            depth,
            depth_source,
            intrinsics: k,
            world_from_cam: pose,
            metric: false,
            has_depth,
            source: path,
        }))
    }
}

type DepthFault = (PathBuf, &'static str, String);

/// Reads `<root>/<scene>/<frame>.{npy,exr}` as a depth map of the frame's size.
fn external_depth(
    root: &Path,
    scene: &str,
    frame: &str,
    size: (u32, u32),
    limits: &Limits,
) -> Result<geloc_core::DepthMap, DepthFault> {
    let base = root.join(scene);
    let npy = base.join(format!("{frame}.npy"));
    let exr = base.join(format!("{frame}.exr"));
    let (path, dims, data) = if npy.is_file() {
        let a = read_npy(&npy, limits).map_err(|e| (npy.clone(), "bad_depth", e.to_string()))?;
        let dims = match a.shape[..] {
            [h, w] | [h, w, 1] => (w, h),
            _ => {
                return Err((
                    npy.clone(),
                    "bad_depth",
                    format!("{}: shape {:?}, expected [H, W]", npy.display(), a.shape),
                ))
            }
        };
        let data = a
            .to_f32()
            .map_err(|e| (npy.clone(), "bad_depth", format!("{}: {e}", npy.display())))?;
        (npy, dims, data)
    } else if exr.is_file() {
        let d =
            read_exr_depth(&exr, limits).map_err(|e| (exr.clone(), "bad_depth", e.to_string()))?;
        (exr, (d.width, d.height), d.data)
    } else {
        return Err((
            npy,
            "missing_depth",
            "no external depth (.npy or .exr) for this frame".into(),
        ));
    };
    depth_f32(&path, dims, size, data).map(|(d, _)| d).map_err(|f| (f.path, f.reason, f.detail))
}
