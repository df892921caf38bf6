//! ScanNet++ raw release (datasets.md §2.1-2.5): per scene `<root>/data/<scene_id>/`, the
//! iPhone stream (`iphone/{rgb, rgb_masks, depth.bin | depth, colmap}`, after the toolkit's
//! `prepare_iphone_data.py` RGB extraction; module `iphone`) and the DSLR stream
//! (`dslr/{resized_images, resized_anon_masks, colmap}` with depth rendered from
//! `scans/mesh_aligned_0.05.ply`; module `dslr`).
//!
//! Scenes are the `<scene_id>`s with an `iphone/colmap/` or a `dslr/colmap/` model. A scene's
//! frames are the images of both models (a v2 `iphone/` or `video/` name prefix is stripped),
//! with the file stem as id (`DSC01234`, `frame_000120`), in byte order of the ids (all DSLR
//! frames, then all iPhone frames): one view-store scene holds both devices, as DUSt3R mixes
//! them in its ScanNet++ scenes. Poses from `images.txt` (world-to-camera). All intrinsics
//! are delivered in the pixel-centre convention (COLMAP's +0.5 is removed; DUSt3R's processed
//! ScanNet++ intrinsics keep it and its loaders read them as OpenCV, the upstream bug not
//! copied). Metric. Distorted cameras of both devices are undistorted to a pinhole camera
//! ([`crate::undistort`]: DSLR `OPENCV_FISHEYE`, iPhone `OPENCV`).

mod dslr;
mod iphone;

use std::path::Path;

pub use dslr::{mesh_path, ZFAR, ZNEAR};
pub use iphone::{nearest_resize, video_frame_index};

use super::common::{found_scenes, scene_ref, send_frames, subdirs};
use crate::adapter::{Adapter, AdapterError, SceneRef, Sink};
use crate::formats::colmap::{read_model, Image, Model};
use crate::limits::Limits;

/// The ScanNet++ adapter (iPhone and DSLR).
#[derive(Debug, Clone, Copy, Default)]
pub struct ScannetPp;

const NAME: &str = "scannetpp";

/// Which device a frame comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Device {
    Dslr,
    Iphone,
}

impl Adapter for ScannetPp {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "ScanNet++ iPhone (rgb/, rgb_masks/, depth.bin or depth/ mm PNG, COLMAP) and DSLR \
         (fisheye undistorted, anon masks, depth rendered from the scan mesh); metric"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        let data = root.join("data");
        let mut scenes = Vec::new();
        if data.is_dir() {
            for (sid, dir) in subdirs(&data)? {
                if dir.join("iphone").join("colmap").is_dir()
                    || dir.join("dslr").join("colmap").is_dir()
                {
                    scenes.push(scene_ref(NAME, root, sid));
                }
            }
        }
        found_scenes(NAME, root, scenes, "no data/<scene_id>/{iphone,dslr}/colmap directories")
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let sdir = scene.root.join("data").join(&scene.name);
        let idir = sdir.join("iphone");
        let ddir = sdir.join("dslr");
        let (imodel, dmodel) = (idir.join("colmap"), ddir.join("colmap"));
        if !imodel.is_dir() && !dmodel.is_dir() {
            return Err(AdapterError::Missing {
                path: imodel,
                what: "ScanNet++ iPhone or DSLR COLMAP model",
            });
        }
        let imodel = if imodel.is_dir() { Some(read_model(&imodel, limits)?) } else { None };
        let dmodel = if dmodel.is_dir() { Some(read_model(&dmodel, limits)?) } else { None };
        let mut frames: Vec<(String, (Device, String, &Image))> = Vec::new();
        for (dev, model) in [(Device::Dslr, &dmodel), (Device::Iphone, &imodel)] {
            for im in model.iter().flat_map(|m| m.images.values()) {
                let n = im.name.trim_start_matches("iphone/").trim_start_matches("video/");
                let stem = Path::new(n).file_stem().and_then(|s| s.to_str()).unwrap_or(n);
                frames.push((stem.to_owned(), (dev, n.to_owned(), im)));
            }
        }
        frames.sort_by(|a, b| a.0.cmp(&b.0));
        let wanted: Vec<usize> = frames
            .iter()
            .filter(|f| f.1 .0 == Device::Iphone)
            .filter_map(|f| video_frame_index(&f.0))
            .collect();
        let bin =
            if imodel.is_some() { iphone::load_depth_bin(&idir, &wanted, limits) } else { None };
        let mut iphone = iphone::IphoneReader::new(scene, idir.clone(), bin);
        let mut dslr = dmodel.as_ref().map(|_| dslr::DslrReader::new(scene, &sdir, limits));
        let cam = |m: &Option<Model>, im: &Image| {
            m.as_ref().and_then(|m| m.cameras.get(&im.camera_id)).cloned()
        };
        // The per-camera plans (undistortion maps) first: the frames then read in parallel.
        for (_, (dev, _, im)) in &frames {
            match (dev, dmodel.as_ref(), imodel.as_ref()) {
                (Device::Dslr, Some(m), _) => {
                    if let (Some(r), Some(c)) = (dslr.as_mut(), m.cameras.get(&im.camera_id)) {
                        r.prepare(c);
                    }
                }
                (Device::Iphone, _, Some(m)) => {
                    if let Some(c) = m.cameras.get(&im.camera_id) {
                        iphone.prepare(c, limits);
                    }
                }
                _ => {}
            }
        }
        let (iphone, dslr) = (iphone, dslr);
        send_frames(&scene.name, frames, sink, |stem, (dev, name, im)| match dev {
            Device::Iphone => {
                let c = cam(&imodel, im);
                iphone.view(&name, stem, im, c.as_ref(), limits)
            }
            Device::Dslr => {
                let c = cam(&dmodel, im);
                match dslr.as_ref() {
                    Some(r) => r.view(&name, stem, im, c.as_ref(), limits),
                    None => unreachable_dslr(&ddir),
                }
            }
        });
        Ok(())
    }
}

/// DSLR frames exist only when the DSLR model was read (kept as an error, never a panic).
fn unreachable_dslr(ddir: &Path) -> Result<crate::adapter::RawView, super::common::Fault> {
    Err(super::common::Fault::new(ddir, "missing_model", "DSLR model not loaded"))
}
