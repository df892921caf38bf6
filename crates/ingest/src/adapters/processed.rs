//! DUSt3R-preprocessed layouts served under the raw dataset's name: [`Layered`] dispatches
//! each root to the processed reader when that layout is detected there and to the raw
//! reader otherwise (so `geloc ingest --dataset co3d` reads both), and the per-frame helpers
//! the processed readers share (camera from a per-frame npz, the view built from an image, a
//! camera and a depth reader). datasets.md §1.2, §2.2, §3.2, §4.2, §5.2 and §6 document the
//! layouts; each reader lives in `<dataset>_processed.rs`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use geloc_core::convert::extrinsics::{world_from_cam_row_major_4x4, PoseDirection};
use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use nalgebra::Matrix3;

use super::common::{
    depth_f32, load_rgb_complete, npz_f64s, open_npz, send_frames, stems_with_suffix, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::formats::exr::read_exr_depth;
use crate::limits::Limits;

/// A raw-layout adapter and its DUSt3R-processed twin under one name.
pub struct Layered {
    raw: Arc<dyn Adapter>,
    processed: Arc<dyn Adapter>,
    detect: fn(&Path) -> bool,
    description: &'static str,
}

impl Layered {
    /// `raw` and `processed` (same name); `detect(root)` says whether `root` holds the
    /// processed layout.
    pub fn new(
        raw: Arc<dyn Adapter>,
        processed: Arc<dyn Adapter>,
        detect: fn(&Path) -> bool,
        description: &'static str,
    ) -> Self {
        Self { raw, processed, detect, description }
    }

    fn pick(&self, root: &Path) -> &dyn Adapter {
        if (self.detect)(root) {
            self.processed.as_ref()
        } else {
            self.raw.as_ref()
        }
    }
}

impl Adapter for Layered {
    fn name(&self) -> &'static str {
        self.raw.name()
    }

    fn description(&self) -> &'static str {
        self.description
    }

    fn metric(&self) -> bool {
        self.raw.metric()
    }

    fn has_depth(&self) -> bool {
        self.raw.has_depth()
    }

    fn list_scenes(&self, root: &Path, limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        self.pick(root).list_scenes(root, limits)
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        self.pick(&scene.root).read_scene(scene, limits, sink)
    }
}

/// The `Layered` adapter of a raw adapter and its processed twin, as an `Arc`.
pub fn layered<R: Adapter + 'static, P: Adapter + 'static>(
    raw: R,
    processed: P,
    detect: fn(&Path) -> bool,
    description: &'static str,
) -> Arc<dyn Adapter> {
    Arc::new(Layered::new(Arc::new(raw), Arc::new(processed), detect, description))
}

/// K from a row-major 3x3 and the camera-to-world pose from a row-major 4x4; invalid values
/// are `invalid_camera` faults naming `path`.
pub(crate) fn camera(
    path: &Path,
    k: &[f64; 9],
    c2w: &[f64; 16],
) -> Result<(Intrinsics, WorldFromCam), Fault> {
    let bad = |e: geloc_core::CoreError| {
        Fault::new(path, "invalid_camera", format!("{}: {e}", path.display()))
    };
    let k = Intrinsics::from_matrix(&Matrix3::from_row_slice(k)).map_err(bad)?;
    let pose = world_from_cam_row_major_4x4(PoseDirection::CamToWorld, c2w).map_err(bad)?;
    Ok((k, pose))
}

/// The 3x3 K under `k_key` and the 4x4 camera-to-world pose under `pose_key` of a per-frame
/// npz.
pub(crate) fn npz_camera(
    path: &Path,
    k_key: &str,
    pose_key: &str,
    limits: &Limits,
) -> Result<(Intrinsics, WorldFromCam), Fault> {
    let mut z = open_npz(path, limits)?;
    let k = npz_f64s::<9>(&mut z, k_key, path)?;
    let p = npz_f64s::<16>(&mut z, pose_key, path)?;
    camera(path, &k, &p)
}

/// f32 depth from a single-channel EXR of the image size.
pub(crate) fn exr_depth(path: &Path, size: (u32, u32), limits: &Limits) -> Result<DepthMap, Fault> {
    if !path.is_file() {
        return Err(Fault::new(path, "missing_depth", "depth EXR not found"));
    }
    let exr = read_exr_depth(path, limits).map_err(|e| Fault::new(path, "bad_depth", e))?;
    depth_f32(path, (exr.width, exr.height), size, exr.data).map(|(d, _)| d)
}

/// File names of one frame of a "flat" processed scene: `<id><npz>` (3x3 `intrinsics`, 4x4
/// `cam2world`), `<id><image>` and `<id><exr>` side by side in the scene folder (DUSt3R's
/// MegaDepth and Waymo outputs).
pub(crate) struct FlatSuffixes {
    /// Suffix of the camera npz, which also names the frames (e.g. `.jpg.npz`).
    pub npz: &'static str,
    /// Suffix of the colour image.
    pub image: &'static str,
    /// Suffix of the f32 depth EXR.
    pub exr: &'static str,
}

/// Reads every frame of a flat processed scene (see [`FlatSuffixes`]) into `sink`.
pub(crate) fn read_flat_scene(
    dataset: &'static str,
    scene: &SceneRef,
    suffixes: &FlatSuffixes,
    metric: bool,
    limits: &Limits,
    sink: &mut Sink<'_>,
) -> Result<(), AdapterError> {
    let dir = scene.root.join(&scene.name);
    let frames = stems_with_suffix(&dir, suffixes.npz)?.into_iter().map(|n| (n, ()));
    send_frames(&scene.name, frames, sink, |id, ()| {
        let npz = dir.join(format!("{id}{}", suffixes.npz));
        let (k, pose) = npz_camera(&npz, "intrinsics", "cam2world", limits)?;
        let files = FrameFiles {
            dataset,
            scene,
            frame_id: id,
            image: dir.join(format!("{id}{}", suffixes.image)),
            metric,
        };
        let exr = dir.join(format!("{id}{}", suffixes.exr));
        files.view(k, pose, limits, |size| exr_depth(&exr, size, limits))
    });
    Ok(())
}

/// What a processed frame is made of.
pub(crate) struct FrameFiles<'a> {
    /// Adapter name.
    pub dataset: &'static str,
    /// Scene.
    pub scene: &'a SceneRef,
    /// Frame id.
    pub frame_id: &'a str,
    /// Colour image.
    pub image: PathBuf,
    /// Whether the dataset is metric.
    pub metric: bool,
}

impl FrameFiles<'_> {
    /// Loads the image, then the depth (`depth(image size)`), into a view with `k` and `pose`.
    pub(crate) fn view(
        self,
        k: Intrinsics,
        pose: WorldFromCam,
        limits: &Limits,
        depth: impl FnOnce((u32, u32)) -> Result<DepthMap, Fault>,
    ) -> Result<RawView, Fault> {
        let (rgb, w, h) = load_rgb_complete(&self.image, limits)?;
        let depth = depth((w, h))?;
        Ok(RawView {
            dataset: self.dataset,
            scene: self.scene.name.clone(),
            frame_id: self.frame_id.to_owned(),
            rgb,
            width: w,
            height: h,
            depth: Some(depth),
            depth_source: DepthSource::Dataset,
            intrinsics: k,
            world_from_cam: pose,
            metric: self.metric,
            has_depth: true,
            source: self.image,
        })
    }
}

/// A frame of a `scene_metadata.npz`: image name, its intrinsics row (3x3 row-major, or
/// ARKitScenes' `[w, h, fx, fy, cx, cy]`) and row-major camera-to-world pose.
pub type MetaFrame = (String, (Vec<f64>, [f64; 16]));

/// Reads `images` (N names), `intrinsics` (N rows of equal length) and `trajectories`
/// (N,4,4) of a DUSt3R `scene_metadata.npz`, sorted by image name.
pub(crate) fn read_scene_metadata(
    path: &Path,
    limits: &Limits,
) -> Result<Vec<MetaFrame>, AdapterError> {
    if !path.is_file() {
        return Err(AdapterError::Missing { path: path.to_path_buf(), what: "scene_metadata.npz" });
    }
    let mut z = crate::formats::npz::Npz::open(path, limits)?;
    let names = z.array("images")?.to_strings().map_err(|e| bad_npz(path, "images", e))?;
    let k = z.array("intrinsics")?.to_f64().map_err(|e| bad_npz(path, "intrinsics", e))?;
    let t = z.array("trajectories")?.to_f64().map_err(|e| bad_npz(path, "trajectories", e))?;
    let n = names.len();
    if n == 0 || k.len() % n != 0 || t.len() != 16 * n {
        return Err(bad_npz(
            path,
            "intrinsics",
            format!("{n} images but {} intrinsics and {} trajectory values", k.len(), t.len()),
        ));
    }
    let kn = k.len() / n;
    let mut frames: Vec<MetaFrame> = names
        .into_iter()
        .zip(k.chunks_exact(kn).zip(t.chunks_exact(16)))
        .map(|(name, (kk, tt))| {
            let mut pose = [0.0; 16];
            pose.copy_from_slice(tt);
            (name, (kk.to_vec(), pose))
        })
        .collect();
    frames.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(frames)
}

/// A format error naming the npz file and key.
pub(crate) fn bad_npz(path: &Path, key: &str, e: impl std::fmt::Display) -> AdapterError {
    crate::error::FormatError::new(
        path,
        crate::error::Format::Npz,
        crate::error::ErrorKind::Invalid(format!("{key}: {e}")),
    )
    .into()
}

/// CO3Dv2: raw release or DUSt3R-processed.
pub fn builtin_co3d() -> Arc<dyn Adapter> {
    layered(
        super::co3d::Co3d,
        super::co3d_processed::Co3dProcessed,
        super::co3d_processed::detect,
        "CO3Dv2 raw (frame_annotations.jgz, f16-bit depth PNGs, depth masks) or DUSt3R-processed \
         (images/*.npz, depth / maximum_depth); not metric",
    )
}

/// ScanNet++: iPhone raw or DUSt3R-processed.
pub fn builtin_scannetpp() -> Arc<dyn Adapter> {
    layered(
        super::scannetpp::ScannetPp,
        super::scannetpp_processed::ScannetPpProcessed,
        super::scannetpp_processed::detect,
        "ScanNet++ raw (COLMAP model, rgb/, depth/ mm PNG, masks) or DUSt3R-processed \
         (scene_metadata.npz, intrinsics fixed by -0.5 px); metric",
    )
}

/// ARKitScenes: raw or DUSt3R-processed.
pub fn builtin_arkitscenes() -> Arc<dyn Adapter> {
    layered(
        super::arkitscenes::ArkitScenes,
        super::arkitscenes_processed::ArkitScenesProcessed,
        super::arkitscenes_processed::detect,
        "ARKitScenes raw (lowres_wide, lowres_depth mm, .pincam, .traj, sky direction) or \
         DUSt3R-processed (vga_wide + scene_metadata.npz); metric",
    )
}

/// MegaDepth: dense*/imgs + h5 depth + undistorted model, or DUSt3R-processed.
pub fn builtin_megadepth() -> Arc<dyn Adapter> {
    layered(
        super::megadepth::MegaDepth,
        super::megadepth_processed::MegaDepthProcessed,
        super::megadepth_processed::detect,
        "MegaDepth raw (dense*/imgs, depths/*.h5, undistorted COLMAP model) or DUSt3R-processed \
         (<name>.jpg.{jpg,exr,npz}); SfM units, not metric",
    )
}

/// Waymo Open: TFRecord segments or DUSt3R-processed.
pub fn builtin_waymo() -> Arc<dyn Adapter> {
    layered(
        super::waymo::Waymo,
        super::waymo_processed::WaymoProcessed,
        super::waymo_processed::detect,
        "Waymo Open v1 TFRecord segments or DUSt3R-processed (<segment>.tfrecord/{f}_{cam}.{jpg,exr,npz}); metric",
    )
}
