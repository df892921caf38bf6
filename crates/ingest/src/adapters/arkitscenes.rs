//! ARKitScenes raw release: `<root>[/raw]/{Training,Validation}/<video_id>/` with
//! `lowres_wide/` RGB, `lowres_depth/` uint16 mm, `lowres_wide_intrinsics/*.pincam` and
//! `lowres_wide.traj` (datasets.md §3.1-3.5).
//!
//! Scenes are `<fold>/<video_id>`; frames are the `lowres_wide/<video_id>_<ts>.png` images in
//! timestamp order, with `<ts>` (three decimals) as id. Per frame:
//! - intrinsics from the `.pincam` at `ts`, else `ts - 0.001`, else `ts + 0.001` (Apple's
//!   loader tolerance); the principal point is taken as OpenCV pixel-centre (Apple
//!   back-projects integer pixel coordinates with `K^-1`); its size must equal the image's;
//! - pose: the `.traj` (world-to-camera axis-angle + translation, timestamps rounded to
//!   three decimals as DUSt3R does) interpolated at `ts` by
//!   `geloc_core::convert::trajectory::interpolate` (slerp + linear centre; no
//!   extrapolation: a frame outside the trajectory is a skip);
//! - depth: `lowres_depth/<video_id>_<ts>.png` in millimetres (0 = invalid; a missing file
//!   gives a view without depth, since not every asset exists at every timestamp);
//! - sky direction from `metadata.csv` (at the root or `raw/`, columns `video_id` and
//!   `sky_direction`; a video not listed is treated as `Up`): `Left` is rotated 90 deg
//!   clockwise, `Right` 90 deg counter-clockwise, `Down` 180 deg, as Apple does. Image, depth,
//!   K and pose are rotated with `geloc_core::convert::rotate`, whose principal point is exact
//!   (DUSt3R keeps `cx`, `cy`, an error of |W-1-2cx| px); rotated images are re-encoded as PNG.
//!
//! `vga_wide` (640x480, depth only after upsampling) is not read by this adapter.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use geloc_core::convert::rotate::ImageRotation;
use geloc_core::convert::trajectory::{interpolate, world_from_cam, TrajPose};
use geloc_core::Intrinsics;

use super::common::{
    depth_png16, entries, found_scenes, load_rgb, scene_ref, send_frames, subdirs, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, RgbImage, SceneRef, Sink};
use crate::error::{ErrorKind, Format, FormatError};
use crate::formats::image_size::ImageEncoding;
use crate::formats::pincam::read_pincam;
use crate::formats::traj::read_traj;
use crate::limits::{read_text, Limits};

/// The ARKitScenes adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct ArkitScenes;

const NAME: &str = "arkitscenes";
const FOLDS: [&str; 3] = ["Training", "Validation", "Test"];

/// The raster rotation that makes a video with this `sky_direction` upright.
pub fn rotation_for_sky(sky: &str) -> ImageRotation {
    match sky.trim().to_ascii_lowercase().as_str() {
        "left" => ImageRotation::Cw90,
        "right" => ImageRotation::Ccw90,
        "down" => ImageRotation::Half,
        _ => ImageRotation::None,
    }
}

fn data_root(root: &Path) -> PathBuf {
    let raw = root.join("raw");
    if raw.is_dir() {
        raw
    } else {
        root.to_path_buf()
    }
}

/// `video_id -> sky_direction` from `metadata.csv` (empty when the file is absent).
pub fn read_sky_directions(
    root: &Path,
    limits: &Limits,
) -> Result<BTreeMap<String, String>, AdapterError> {
    let path = data_root(root).join("metadata.csv");
    let mut out = BTreeMap::new();
    if !path.is_file() {
        return Ok(out);
    }
    let text = read_text(&path, Format::Pincam, limits)?;
    let bad = |m: String| FormatError::new(&path, Format::Pincam, ErrorKind::Invalid(m));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (Some(vc), Some(sc)) = (col("video_id"), col("sky_direction")) else {
        return Err(bad("metadata.csv lacks video_id / sky_direction columns".into()).into());
    };
    for line in lines.filter(|l| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if let (Some(v), Some(s)) = (cells.get(vc), cells.get(sc)) {
            out.insert((*v).to_owned(), (*s).to_owned());
        }
    }
    Ok(out)
}

impl Adapter for ArkitScenes {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "ARKitScenes raw lowres_wide + lowres_depth (mm) + .pincam + .traj, sky-direction upright (metric)"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        let data = data_root(root);
        let mut scenes = Vec::new();
        for fold in FOLDS {
            let fdir = data.join(fold);
            if !fdir.is_dir() {
                continue;
            }
            for (vid, vdir) in subdirs(&fdir)? {
                if vdir.join("lowres_wide").is_dir() {
                    scenes.push(scene_ref(NAME, root, format!("{fold}/{vid}")));
                }
            }
        }
        found_scenes(
            NAME,
            root,
            scenes,
            "no {Training,Validation}/<video_id>/lowres_wide directories",
        )
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let vdir = data_root(&scene.root).join(&scene.name);
        let vid = scene.name.rsplit('/').next().unwrap_or(&scene.name).to_owned();
        let traj_path = vdir.join("lowres_wide.traj");
        if !traj_path.is_file() {
            return Err(AdapterError::Missing { path: traj_path, what: "ARKitScenes trajectory" });
        }
        let mut poses = Vec::new();
        for e in read_traj(&traj_path, limits)? {
            let pose = world_from_cam(e.axis_angle, e.translation)
                .map_err(|source| AdapterError::Core { path: traj_path.clone(), source })?;
            poses.push(TrajPose {
                timestamp: (e.timestamp * 1000.0).round() / 1000.0,
                world_from_cam: pose,
            });
        }
        poses.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
        let sky = read_sky_directions(&scene.root, limits)?;
        let rot = sky.get(&vid).map_or(ImageRotation::None, |s| rotation_for_sky(s));
        let prefix = format!("{vid}_");
        let mut frames: Vec<(f64, String, PathBuf)> = Vec::new();
        for p in entries(&vdir.join("lowres_wide"))? {
            let Some(name) = p.file_name().and_then(|n| n.to_str()) else { continue };
            let Some(ts) = name.strip_prefix(&prefix).and_then(|s| s.strip_suffix(".png")) else {
                continue;
            };
            if let Ok(t) = ts.parse::<f64>() {
                frames.push((t, ts.to_owned(), p.clone()));
            }
        }
        frames.sort_by(|a, b| a.0.total_cmp(&b.0));
        let ctx = Ctx { scene, vdir: &vdir, vid: &vid, poses: &poses, traj: &traj_path, rot };
        let frames = frames.into_iter().map(|(t, ts, img)| (ts, (t, img)));
        send_frames(&scene.name, frames, sink, |ts, (t, img)| ctx.frame(t, ts, &img, limits));
        Ok(())
    }
}

struct Ctx<'a> {
    scene: &'a SceneRef,
    vdir: &'a Path,
    vid: &'a str,
    poses: &'a [TrajPose],
    traj: &'a Path,
    rot: ImageRotation,
}

impl Ctx<'_> {
    fn frame(&self, t: f64, ts: &str, img: &Path, limits: &Limits) -> Result<RawView, Fault> {
        let (rgb, w, h) = load_rgb(img, limits)?;
        let idir = self.vdir.join("lowres_wide_intrinsics");
        let pincam = [t, t - 0.001, t + 0.001]
            .iter()
            .map(|c| idir.join(format!("{}_{c:.3}.pincam", self.vid)))
            .find(|p| p.is_file())
            .ok_or_else(|| {
                Fault::new(
                    &idir.join(format!("{}_{ts}.pincam", self.vid)),
                    "missing_intrinsics",
                    "no .pincam within +-0.001 s",
                )
            })?;
        let pc = read_pincam(&pincam, limits)
            .map_err(|e| Fault::new(&pincam, "invalid_intrinsics", e))?;
        if (pc.width, pc.height) != (w, h) {
            return Err(Fault::new(
                &pincam,
                "size_mismatch",
                format!("pincam is {}x{}, image is {w}x{h}", pc.width, pc.height),
            ));
        }
        let k = Intrinsics::new(pc.fx, pc.fy, pc.cx, pc.cy)
            .map_err(|e| Fault::new(&pincam, "invalid_intrinsics", e))?;
        let pose =
            interpolate(self.poses, t).map_err(|e| Fault::new(self.traj, "invalid_pose", e))?;
        let dpath = self.vdir.join("lowres_depth").join(format!("{}_{ts}.png", self.vid));
        let depth =
            if dpath.is_file() { Some(depth_png16(&dpath, (w, h), 1e-3, limits)?) } else { None };
        let (uw, uh) = (w as usize, h as usize);
        let (rgb, k, pose, depth, (nw, nh)) = if self.rot == ImageRotation::None {
            (rgb, k, pose, depth, (uw, uh))
        } else {
            let rgb = rotate_rgb(&rgb, uw, uh, self.rot, limits)
                .map_err(|e| Fault::new(img, "bad_image", e))?;
            let depth = match depth {
                Some(d) => Some(
                    self.rot.rotate_depth(&d).map_err(|e| Fault::new(&dpath, "bad_depth", e))?,
                ),
                None => None,
            };
            (
                rgb,
                self.rot.intrinsics(&k, uw, uh),
                self.rot.world_from_cam(&pose),
                depth,
                self.rot.rotated_size(uw, uh),
            )
        };
        Ok(RawView {
            dataset: NAME,
            scene: self.scene.name.clone(),
            frame_id: ts.to_owned(),
            rgb,
            width: nw as u32,
            height: nh as u32,
            depth_source: if depth.is_some() { DepthSource::Dataset } else { DepthSource::None },
            depth,
            intrinsics: k,
            world_from_cam: pose,
            metric: true,
            has_depth: true,
            source: img.to_path_buf(),
        })
    }
}

/// Decodes, rotates and re-encodes (PNG) a colour image.
fn rotate_rgb(
    img: &RgbImage,
    w: usize,
    h: usize,
    rot: ImageRotation,
    limits: &Limits,
) -> Result<RgbImage, ErrorKind> {
    limits.array_bytes(&[w as u64, h as u64], 3)?;
    let decoded = image::load_from_memory(&img.bytes).map_err(|e| ErrorKind::decode("image", e))?;
    let rgb = decoded.to_rgb8();
    if (rgb.width() as usize, rgb.height() as usize) != (w, h) {
        return Err(ErrorKind::Invalid("decoded size differs from the header".into()));
    }
    let data = rot
        .rotate_raster::<u8, 3>(rgb.as_raw(), w, h)
        .map_err(|e| ErrorKind::Invalid(e.to_string()))?;
    let (nw, nh) = rot.rotated_size(w, h);
    let mut out = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut out),
        &data,
        nw as u32,
        nh as u32,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| ErrorKind::decode("PNG", e))?;
    Ok(RgbImage { bytes: out, encoding: ImageEncoding::Png })
}
