//! StaticThings3D (robustmvd release, all five archives extracted into one root;
//! datasets.md §1.1).
//!
//! ```text
//! <root>/frames_{cleanpass,finalpass}/TRAIN/{A,B,C}/{seq}/{left,right}/{n:04}.png
//! <root>/depths/TRAIN/{A,B,C}/{seq}/{left,right}/{n:04}.float3      f32 z-depth [H, W]
//! <root>/poses/TRAIN/{A,B,C}/{seq}/{left,right}/{n:04}.float3       world-to-camera 4x4
//! <root>/intrinsics/TRAIN/{A,B,C}/{seq}/{n:04}.float3               K 3x3, shared by both cameras
//! ```
//!
//! DUSt3R's processed layout (`preprocess_staticthings3d.py` output) is read too, when the
//! root has no `frames_*pass/` folder: `<root>/TRAIN/{A,B,C}/{seq}/{left,right}/{n:04}_clean.jpg`,
//! `{n:04}_final.jpg`, `{n:04}.exr` (f32 depth) and `{n:04}.npz` with `intrinsics` (3x3,
//! rescaled) and `cam2world` (4x4 camera-to-world).
//!
//! Scene id `TRAIN/A/0000` (any split folder is accepted), frame id `{n:04}_{left|right}`;
//! frames are the pose files of the scene.
//! The intrinsics file has no camera level (robustmvd's converter links it into `left/` and
//! `right/`; that linked form `intrinsics/.../{cam}/{n}.float3` is read when the shared one
//! is absent). Pass: [`Pass::Clean`] (default) or [`Pass::Final`]. Depth: NaN, infinite and
//! negative values become 0 (robustmvd); background: DUSt3R's loader zeroes `depth > 200`
//! (`mask_bg`, randomly per pair by default). A view store holds one depth per view, so this
//! adapter applies the mask deterministically by default ([`StaticThings3D::default`]) and
//! can keep the background ([`StaticThings3D::keep_background`]). Scene units: not metric.

use std::path::{Path, PathBuf};

use geloc_core::convert::extrinsics::{world_from_cam_row_major_4x4, PoseDirection};
use geloc_core::Intrinsics;
use nalgebra::Matrix3;

use super::common::{
    depth_f32_at_most, found_scenes, has_extension, incompatible, load_rgb_complete, npz_f64s,
    open_npz, scene_ref, send_frames, stems_with_suffix, subdirs, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::formats::float3::read_float3;
use crate::limits::Limits;

const NAME: &str = "staticthings3d";
const CAMERAS: [&str; 2] = ["left", "right"];

/// DUSt3R's background threshold (`depth > 200` is background), scene units.
pub const BACKGROUND_THRESHOLD: f32 = 200.0;

/// Which rendering pass to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pass {
    /// `frames_cleanpass`.
    #[default]
    Clean,
    /// `frames_finalpass` (motion blur, defocus).
    Final,
}

impl Pass {
    /// The folder name.
    pub fn dir(self) -> &'static str {
        match self {
            Pass::Clean => "frames_cleanpass",
            Pass::Final => "frames_finalpass",
        }
    }
}

/// The StaticThings3D adapter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticThings3D {
    /// Rendering pass read.
    pub pass: Pass,
    /// Depths above this are background and set to 0; `None` keeps them.
    pub background_above: Option<f32>,
}

impl Default for StaticThings3D {
    fn default() -> Self {
        Self { pass: Pass::Clean, background_above: Some(BACKGROUND_THRESHOLD) }
    }
}

impl StaticThings3D {
    /// The adapter reading `pass`, background masked.
    pub fn with_pass(pass: Pass) -> Self {
        Self { pass, ..Self::default() }
    }

    /// The same adapter keeping background depth.
    pub fn keep_background(self) -> Self {
        Self { background_above: None, ..self }
    }
}

impl Adapter for StaticThings3D {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "StaticThings3D: clean/final pass PNGs, .float3 depth, world-to-camera poses, shared K (not metric)"
    }

    fn metric(&self) -> bool {
        false
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        let frames = root.join(self.pass.dir());
        if !frames.is_dir() {
            if let Some(scenes) = processed_scenes(root)? {
                return Ok(scenes);
            }
        }
        if !frames.is_dir() || !root.join("poses").is_dir() {
            return Err(incompatible(
                NAME,
                root,
                format!("no {}/ and poses/ folders", self.pass.dir()),
            ));
        }
        let scenes = scenes_under(root, &frames, |q| CAMERAS.iter().any(|c| q.join(c).is_dir()))?;
        let reason = format!("no {}/<split>/<A|B|C>/<seq>/{{left,right}}", self.pass.dir());
        found_scenes(NAME, root, scenes, reason)
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let img_dir = scene.root.join(self.pass.dir()).join(&scene.name);
        if !scene.root.join(self.pass.dir()).is_dir() && scene.root.join(&scene.name).is_dir() {
            return self.read_processed(scene, limits, sink);
        }
        if !img_dir.is_dir() {
            return Err(AdapterError::Missing {
                path: img_dir,
                what: "StaticThings3D scene folder",
            });
        }
        // Frames are the pose files (an image missing for a pose is reported, not hidden).
        let pose_dir = scene.root.join("poses").join(&scene.name);
        let frames = camera_frames(&pose_dir, ".float3")?;
        send_frames(&scene.name, frames, sink, |_, (n, cam)| self.view(scene, &n, cam, limits));
        Ok(())
    }
}

/// A frame: id `{n}_{cam}` and `(n, cam)`.
type CameraFrame = (String, (String, &'static str));

/// The frames `({n}_{cam}, (n, cam))` of a scene: the files `<dir>/{left,right}/{n}<suffix>`,
/// sorted by `(n, cam)`.
fn camera_frames(dir: &Path, suffix: &str) -> Result<Vec<CameraFrame>, AdapterError> {
    let mut frames: Vec<(String, &'static str)> = Vec::new();
    for cam in CAMERAS {
        let d = dir.join(cam);
        if d.is_dir() {
            frames.extend(stems_with_suffix(&d, suffix)?.into_iter().map(|n| (n, cam)));
        }
    }
    frames.sort();
    Ok(frames.into_iter().map(|(n, cam)| (format!("{n}_{cam}"), (n, cam))).collect())
}

/// Scenes `<split>/<letter>/<seq>` of the directories `<base>/<split>/<letter>/<seq>` that
/// satisfy `is_scene`.
fn scenes_under(
    root: &Path,
    base: &Path,
    is_scene: impl Fn(&Path) -> bool,
) -> Result<Vec<SceneRef>, AdapterError> {
    let mut scenes = Vec::new();
    for (split, sdir) in subdirs(base)? {
        for (letter, ldir) in subdirs(&sdir)? {
            for (seq, qdir) in subdirs(&ldir)? {
                if is_scene(&qdir) {
                    scenes.push(scene_ref(NAME, root, format!("{split}/{letter}/{seq}")));
                }
            }
        }
    }
    Ok(scenes)
}

/// Scenes of a DUSt3R-processed root, `None` when it is not one.
fn processed_scenes(root: &Path) -> Result<Option<Vec<SceneRef>>, AdapterError> {
    if !root.is_dir() {
        return Ok(None);
    }
    let mut scenes =
        scenes_under(root, root, |q| CAMERAS.iter().any(|c| has_extension(&q.join(c), "npz")))?;
    scenes.sort();
    Ok((!scenes.is_empty()).then_some(scenes))
}

fn float3_matrix<const N: usize>(
    path: &Path,
    limits: &Limits,
    what: &'static str,
) -> Result<Vec<f64>, Fault> {
    if !path.is_file() {
        let missing = if N == 3 { "missing_intrinsics" } else { "missing_pose" };
        return Err(Fault::new(path, missing, "file not found"));
    }
    let a = read_float3(path, limits).map_err(|e| Fault::new(path, what, e))?;
    if a.shape != [N, N] {
        return Err(Fault::new(
            path,
            what,
            format!("{}: shape {:?}, expected [{N}, {N}]", path.display(), a.shape),
        ));
    }
    Ok(a.data.iter().map(|&v| f64::from(v)).collect())
}

impl StaticThings3D {
    fn read_processed(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let dir = scene.root.join(&scene.name);
        let frames = camera_frames(&dir, ".npz")?;
        send_frames(&scene.name, frames, sink, |_, (n, cam)| {
            self.processed_view(scene, &dir.join(cam), &n, cam, limits)
        });
        Ok(())
    }

    fn processed_view(
        &self,
        scene: &SceneRef,
        dir: &Path,
        n: &str,
        cam: &str,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let npz_path = dir.join(format!("{n}.npz"));
        let mut z = open_npz(&npz_path, limits)?;
        let kv = npz_f64s::<9>(&mut z, "intrinsics", &npz_path)?;
        let pv = npz_f64s::<16>(&mut z, "cam2world", &npz_path)?;
        let bad = |e: geloc_core::CoreError| {
            Fault::new(&npz_path, "invalid_camera", format!("{}: {e}", npz_path.display()))
        };
        let k = Intrinsics::from_matrix(&Matrix3::from_row_slice(&kv)).map_err(bad)?;
        let pose = world_from_cam_row_major_4x4(PoseDirection::CamToWorld, &pv).map_err(bad)?;
        let suffix = match self.pass {
            Pass::Clean => "clean",
            Pass::Final => "final",
        };
        let img_path = dir.join(format!("{n}_{suffix}.jpg"));
        let (rgb, w, h) = load_rgb_complete(&img_path, limits)?;
        let depth_path = dir.join(format!("{n}.exr"));
        if !depth_path.is_file() {
            return Err(Fault::new(&depth_path, "missing_depth", "depth EXR not found"));
        }
        let exr = crate::formats::exr::read_exr_depth(&depth_path, limits)
            .map_err(|e| Fault::new(&depth_path, "bad_depth", e))?;
        // DUSt3R's background mask (depths above the threshold invalid), in the sanitising pass.
        let cap = self.background_above.unwrap_or(f32::INFINITY);
        let (depth, _) =
            depth_f32_at_most(&depth_path, (exr.width, exr.height), (w, h), exr.data, cap)?;
        Ok(RawView {
            dataset: NAME,
            scene: scene.name.clone(),
            frame_id: format!("{n}_{cam}"),
            rgb,
            width: w,
            height: h,
            depth: Some(depth),
            depth_source: DepthSource::Dataset,
            intrinsics: k,
            world_from_cam: pose,
            metric: false,
            has_depth: true,
            source: img_path,
        })
    }

    fn view(
        &self,
        scene: &SceneRef,
        n: &str,
        cam: &str,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let root = &scene.root;
        let s = &scene.name;
        let shared: PathBuf = root.join(format!("intrinsics/{s}/{n}.float3"));
        let k_path = if shared.is_file() {
            shared
        } else {
            root.join(format!("intrinsics/{s}/{cam}/{n}.float3"))
        };
        let kv = float3_matrix::<3>(&k_path, limits, "bad_intrinsics")?;
        let k = Intrinsics::from_matrix(&Matrix3::from_row_slice(&kv)).map_err(|e| {
            Fault::new(&k_path, "bad_intrinsics", format!("{}: {e}", k_path.display()))
        })?;
        let pose_path = root.join(format!("poses/{s}/{cam}/{n}.float3"));
        let pv = float3_matrix::<4>(&pose_path, limits, "bad_pose")?;
        let mut m = [0.0; 16];
        m.copy_from_slice(&pv);
        let pose = world_from_cam_row_major_4x4(PoseDirection::WorldToCam, &m).map_err(|e| {
            Fault::new(&pose_path, "invalid_pose", format!("{}: {e}", pose_path.display()))
        })?;
        let img_path = root.join(format!("{}/{s}/{cam}/{n}.png", self.pass.dir()));
        let (rgb, w, h) = load_rgb_complete(&img_path, limits)?;
        let depth_path = root.join(format!("depths/{s}/{cam}/{n}.float3"));
        if !depth_path.is_file() {
            return Err(Fault::new(&depth_path, "missing_depth", "depth file not found"));
        }
        let d = read_float3(&depth_path, limits)
            .map_err(|e| Fault::new(&depth_path, "bad_depth", e))?;
        let (dh, dw) = match d.shape[..] {
            [dh, dw] => (dh, dw),
            _ => {
                return Err(Fault::new(
                    &depth_path,
                    "bad_depth",
                    format!("{}: shape {:?}, expected [H, W]", depth_path.display(), d.shape),
                ))
            }
        };
        // DUSt3R's background mask (depths above the threshold invalid), in the sanitising pass.
        let cap = self.background_above.unwrap_or(f32::INFINITY);
        let (depth, _) = depth_f32_at_most(&depth_path, (dw, dh), (w, h), d.data, cap)?;
        Ok(RawView {
            dataset: NAME,
            scene: s.clone(),
            frame_id: format!("{n}_{cam}"),
            rgb,
            width: w,
            height: h,
            depth: Some(depth),
            depth_source: DepthSource::Dataset,
            intrinsics: k,
            world_from_cam: pose,
            metric: false,
            has_depth: true,
            source: img_path,
        })
    }
}
