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
//! ReLoc3R's layout is read too (`reloc3r/datasets/realestate10k.py`):
//!
//! ```text
//! <root>/{split}_metadata_pairs.npz   img_pairs (N x 2 paths under images/), camera_params
//!                                     (N x 2 pixel K, used as stored), w2c (N x 2 4x4)
//! <root>/images/<path>                 the frames
//! ```
//!
//! Its scenes are `{split}_pairs/<parent folder of the image path>`, frames the image file
//! stems; an image listed in several pairs is delivered once (its first occurrence). The
//! pairs themselves are ReLoc3R's pair source ([`read_metadata_pairs`]). `img_pairs` must be
//! a string array: an object (pickled) array is refused with a message saying so.
//!
//! Optionally a user-supplied depth folder (e.g. predicted depth) is attached
//! ([`RealEstate10K::with_external_depth`]):
//!
//! ```text
//! <depth_root>/<split>/<clip_id>/<timestamp_us>.{npy,exr}   f32 (or f64 / f16) z-depth, H x W
//! ```
//!
//! (in general `<depth_root>/<scene id>/<frame id>.{npy,exr}`, also for the pairs layout).
//!
//! Such views carry that depth flagged [`DepthSource::External`], `has_depth = true`, and are
//! never metric; a frame whose depth file is missing or unreadable is a [`Skip`](crate::adapter::Skip) with reason
//! `missing_depth` / `bad_depth` (so a store never mixes views with and without depth). Intrinsics are de-normalised for the
//! actual frame size and poses inverted from world-to-camera by `geloc_core::convert`
//! (this file does no convention arithmetic). A frame without an image, or with an
//! unreadable image or invalid camera, is reported as a [`Skip`](crate::adapter::Skip), not
//! an error.

use std::path::{Path, PathBuf};

use geloc_core::convert::extrinsics::{world_from_cam_row_major_3x4, PoseDirection};
use geloc_core::convert::re10k::intrinsics;

use geloc_core::convert::extrinsics::world_from_cam_row_major_4x4;
use geloc_core::Intrinsics;
use nalgebra::Matrix3;

use super::common::{
    depth_f32, entries, found_scenes, load_rgb_complete, require_dir, scene_ref, send_frames, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, RgbImage, SceneRef, Sink};
use crate::error::Format;
use crate::error::{ErrorKind, FormatError};
use crate::formats::exr::read_exr_depth;
use crate::formats::image_size::image_dimensions;
use crate::formats::npy::read_npy;
use crate::formats::npz::Npz;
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

    fn list_scenes(&self, root: &Path, limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let mut scenes = Vec::new();
        for f in entries(root)? {
            let Some(split) =
                f.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_suffix(PAIRS_SUFFIX))
            else {
                continue;
            };
            let pairs = read_metadata_pairs(&f, limits)?;
            let mut parents: Vec<&str> =
                pairs.iter().flat_map(|p| &p.images).map(|(path, _, _)| parent_of(path)).collect();
            parents.sort_unstable();
            parents.dedup();
            for parent in parents {
                scenes.push(scene_ref(NAME, root, format!("{split}_pairs/{parent}")));
            }
        }
        for split in entries(root)? {
            let Some(split_name) = split.file_name().and_then(|s| s.to_str()) else { continue };
            if !split.is_dir() || split_name == "frames" {
                continue;
            }
            for f in entries(&split)? {
                if f.extension().is_some_and(|e| e == "txt") && f.is_file() {
                    if let Some(clip) = f.file_stem().and_then(|s| s.to_str()) {
                        scenes.push(scene_ref(NAME, root, format!("{split_name}/{clip}")));
                    }
                }
            }
        }
        let reason = "no <split>/<clip_id>.txt camera files nor {split}_metadata_pairs.npz";
        found_scenes(NAME, root, scenes, reason)
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        if let Some((split, parent)) = scene.name.split_once("_pairs/") {
            let npz = scene.root.join(format!("{split}{PAIRS_SUFFIX}"));
            if npz.is_file() {
                return self.read_pairs_scene(scene, &npz, parent, limits, sink);
            }
        }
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
        let frames = frames.into_iter().map(|fr| (fr.timestamp_us.to_string(), fr));
        send_frames(&scene.name, frames, sink, |frame_id, fr| {
            let found = FRAME_EXTS
                .iter()
                .map(|e| frame_dir.join(format!("{frame_id}.{e}")))
                .find(|p| p.is_file());
            let Some(path) = found else {
                return Err(Fault::new(
                    &frame_dir.join(format!("{frame_id}.jpg")),
                    "missing_image",
                    "no extracted frame at this timestamp",
                ));
            };
            self.view(scene, frame_id, &fr, path, &cam_path, limits)
        });
        Ok(())
    }
}

const PAIRS_SUFFIX: &str = "_metadata_pairs.npz";

fn parent_of(path: &str) -> &str {
    path.rsplit_once('/').map_or("", |(p, _)| p)
}

/// One pair of ReLoc3R's `{split}_metadata_pairs.npz`.
#[derive(Debug, Clone, PartialEq)]
pub struct MetadataPair {
    /// The two views: image path (relative to `images/`), pixel K (row-major 3x3) and
    /// world-to-camera 4x4 (row-major), as stored.
    pub images: [(String, [f64; 9], [f64; 16]); 2],
}

/// Reads ReLoc3R's `{split}_metadata_pairs.npz` (keys `img_pairs`, `camera_params`, `w2c`).
pub fn read_metadata_pairs(path: &Path, limits: &Limits) -> Result<Vec<MetadataPair>, FormatError> {
    let err = |k| FormatError::new(path, Format::Npz, k);
    let mut z = Npz::open(path, limits)?;
    let hint = "an object array needs Python's pickle; re-save it with img_pairs.astype(str)";
    let imgs = z.array("img_pairs").map_err(|e| match e.kind {
        ErrorKind::Unsupported(m) => FormatError::new(
            &e.path,
            e.format,
            ErrorKind::Unsupported(format!("img_pairs: {m} ({hint})")),
        ),
        _ => e,
    })?;
    let names = imgs
        .to_strings()
        .map_err(|e| err(ErrorKind::Unsupported(format!("img_pairs: {e} ({hint})"))))?;
    let n = imgs.shape.first().copied().unwrap_or(0);
    if imgs.shape != [n, 2] {
        return Err(err(ErrorKind::Invalid(format!(
            "img_pairs shape {:?}, expected [N, 2]",
            imgs.shape
        ))));
    }
    let k = z.array("camera_params")?;
    let w = z.array("w2c")?;
    if k.shape != [n, 2, 3, 3] || w.shape != [n, 2, 4, 4] {
        return Err(err(ErrorKind::Invalid(format!(
            "camera_params {:?} / w2c {:?}, expected [{n}, 2, 3, 3] / [{n}, 2, 4, 4]",
            k.shape, w.shape
        ))));
    }
    let kv = k.to_f64().map_err(err)?;
    let wv = w.to_f64().map_err(err)?;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let side = |s: usize| {
            let j = 2 * i + s;
            let mut kk = [0.0; 9];
            kk.copy_from_slice(&kv[9 * j..9 * j + 9]);
            let mut ww = [0.0; 16];
            ww.copy_from_slice(&wv[16 * j..16 * j + 16]);
            (names[j].clone(), kk, ww)
        };
        out.push(MetadataPair { images: [side(0), side(1)] });
    }
    Ok(out)
}

impl RealEstate10K {
    fn read_pairs_scene(
        &self,
        scene: &SceneRef,
        npz: &Path,
        parent: &str,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let pairs = read_metadata_pairs(npz, limits)?;
        let mut seen = std::collections::BTreeMap::new();
        for (path, k, w) in pairs.into_iter().flat_map(|p| p.images) {
            if parent_of(&path) == parent {
                seen.entry(path).or_insert((k, w));
            }
        }
        let mut frames: Vec<(String, String, [f64; 9], [f64; 16])> = seen
            .into_iter()
            .map(|(path, (k, w))| {
                let stem = path.rsplit('/').next().unwrap_or(&path);
                let id = stem.rsplit_once('.').map_or(stem, |(s, _)| s).to_owned();
                (id, path, k, w)
            })
            .collect();
        frames.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
        let frames = frames.into_iter().map(|(id, rel, k, w)| (id, (rel, k, w)));
        send_frames(&scene.name, frames, sink, |id, (rel, k, w)| {
            let img = scene.root.join("images").join(&rel);
            self.pairs_view(scene, id, &img, &k, &w, npz, limits)
        });
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn pairs_view(
        &self,
        scene: &SceneRef,
        id: &str,
        img: &Path,
        k: &[f64; 9],
        w: &[f64; 16],
        npz: &Path,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let bad = |reason, e: geloc_core::CoreError| {
            Fault::new(npz, reason, format!("{}: {}: {e}", npz.display(), id))
        };
        let k = Intrinsics::from_matrix(&Matrix3::from_row_slice(k))
            .map_err(|e| bad("invalid_intrinsics", e))?;
        let pose = world_from_cam_row_major_4x4(PoseDirection::WorldToCam, w)
            .map_err(|e| bad("invalid_pose", e))?;
        let (rgb, width, height) = load_rgb_complete(img, limits)?;
        let depth = match &self.external_depth {
            None => None,
            Some(root) => Some(external_depth(root, &scene.name, id, (width, height), limits)?),
        };
        let has_depth = depth.is_some();
        Ok(RawView {
            dataset: NAME,
            scene: scene.name.clone(),
            frame_id: id.to_owned(),
            rgb,
            width,
            height,
            depth_source: if has_depth { DepthSource::External } else { DepthSource::None },
            depth,
            intrinsics: k,
            world_from_cam: pose,
            metric: false,
            has_depth,
            source: img.to_path_buf(),
        })
    }

    fn view(
        &self,
        scene: &SceneRef,
        frame_id: &str,
        fr: &crate::formats::re10k::Re10kFrame,
        path: PathBuf,
        cam_path: &Path,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let bytes = read_file(&path, Format::Image, limits)
            .map_err(|e| Fault::new(&path, "unreadable_image", e))?;
        let (encoding, width, height) =
            image_dimensions(&bytes).map_err(|e| Fault::new(&path, "bad_image", e))?;
        let k = intrinsics([fr.fx, fr.fy, fr.cx, fr.cy], width as usize, height as usize)
            .map_err(|e| Fault::new(cam_path, "invalid_intrinsics", e))?;
        let mut w2c = [0.0; 12];
        for (i, v) in fr.cam_from_world.iter().flatten().enumerate() {
            w2c[i] = *v;
        }
        let pose = world_from_cam_row_major_3x4(PoseDirection::WorldToCam, &w2c)
            .map_err(|e| Fault::new(cam_path, "invalid_pose", e))?;
        let (depth, depth_source) = match &self.external_depth {
            None => (None, DepthSource::None),
            Some(root) => {
                let d = external_depth(root, &scene.name, frame_id, (width, height), limits)?;
                (Some(d), DepthSource::External)
            }
        };
        let has_depth = depth.is_some();
        Ok(RawView {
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
        })
    }
}

/// Reads `<root>/<scene>/<frame>.{npy,exr}` as a depth map of the frame's size.
fn external_depth(
    root: &Path,
    scene: &str,
    frame: &str,
    size: (u32, u32),
    limits: &Limits,
) -> Result<geloc_core::DepthMap, Fault> {
    let base = root.join(scene);
    let npy = base.join(format!("{frame}.npy"));
    let exr = base.join(format!("{frame}.exr"));
    let (path, dims, data) = if npy.is_file() {
        let a = read_npy(&npy, limits).map_err(|e| Fault::new(&npy, "bad_depth", e))?;
        let dims = match a.shape[..] {
            [h, w] | [h, w, 1] => (w, h),
            _ => {
                return Err(Fault::new(
                    &npy,
                    "bad_depth",
                    format!("{}: shape {:?}, expected [H, W]", npy.display(), a.shape),
                ))
            }
        };
        let data = a
            .to_f32()
            .map_err(|e| Fault::new(&npy, "bad_depth", format!("{}: {e}", npy.display())))?;
        (npy, dims, data)
    } else if exr.is_file() {
        let d = read_exr_depth(&exr, limits).map_err(|e| Fault::new(&exr, "bad_depth", e))?;
        (exr, (d.width, d.height), d.data)
    } else {
        return Err(Fault::new(
            &npy,
            "missing_depth",
            "no external depth (.npy or .exr) for this frame",
        ));
    };
    depth_f32(&path, dims, size, data).map(|(d, _)| d)
}
