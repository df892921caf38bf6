//! Shared by the `store_*` tests: a deterministic fake [`Adapter`] (PNG and JPEG frames,
//! depth with invalid pixels or none, exact K and poses, configurable skips and bad scenes)
//! and directory helpers.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use geloc_ingest::adapter::{
    Adapter, AdapterError, DepthSource, RawView, RgbImage, SceneItem, SceneRef, Sink, Skip,
};
use geloc_ingest::formats::image_size::ImageEncoding;
use geloc_ingest::run::IngestOptions;
use geloc_ingest::store::rgb::{encode_jpeg, encode_png, Rgb8};
use geloc_ingest::Limits;
use nalgebra::{Matrix3, Rotation3, Vector3};

pub const W: u32 = 24;
pub const H: u32 = 16;

/// One fake scene.
#[derive(Debug, Clone)]
pub struct FakeScene {
    pub name: String,
    pub frames: usize,
    /// Frames reported as `missing_image` skips.
    pub skip_frames: Vec<usize>,
    /// The scene fails with `AdapterError::Missing`.
    pub bad: bool,
    /// The frames in delivery order, when not `0..frames` (may repeat or go backwards).
    pub order: Option<Vec<usize>>,
    /// The scene fails with `AdapterError::Missing` after delivering this many frames.
    pub fail_after: Option<usize>,
}

impl FakeScene {
    pub fn new(name: &str, frames: usize) -> Self {
        FakeScene {
            name: name.into(),
            frames,
            skip_frames: vec![],
            bad: false,
            order: None,
            fail_after: None,
        }
    }
}

/// A deterministic fake adapter.
#[derive(Debug, Clone)]
pub struct Fake {
    pub scenes: Vec<FakeScene>,
    /// Sleep per scene (crash tests).
    pub delay_ms: u64,
}

pub fn pixels(scene: &str, f: usize) -> Rgb8 {
    let s = scene.bytes().map(u32::from).sum::<u32>();
    let mut data = Vec::new();
    for y in 0..H {
        for x in 0..W {
            let v = (x * 9 + y * 5 + s + f as u32 * 13) % 256;
            data.extend_from_slice(&[v as u8, (255 - v) as u8, ((x * y) % 256) as u8]);
        }
    }
    Rgb8 { width: W, height: H, data }
}

impl Fake {
    pub fn new(scenes: Vec<FakeScene>) -> Self {
        Fake { scenes, delay_ms: 0 }
    }

    /// The exact view the adapter delivers for frame `f` of `scene`.
    pub fn view(&self, root: &Path, scene: &str, f: usize) -> RawView {
        // Every third frame is a JPEG, the others PNG; frames with f % 4 == 3 have no depth.
        let img = pixels(scene, f);
        let (bytes, encoding, ext) = if f % 3 == 2 {
            (encode_jpeg(&img, 90).unwrap(), ImageEncoding::Jpeg, "jpg")
        } else {
            (encode_png(&img).unwrap(), ImageEncoding::Png, "png")
        };
        let depth = (f % 4 != 3).then(|| {
            let data = (0..W * H)
                .map(|i| if i % 7 == 0 { 0.0 } else { 0.5 + i as f32 * 0.013 + f as f32 / 3.0 })
                .collect();
            DepthMap::from_f32(W as usize, H as usize, data).unwrap().0
        });
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.1 + f as f64 * 0.37)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), 0.2);
        let m: Matrix3<f64> = *r.matrix();
        let t = Vector3::new(f as f64 * 0.5, -1.25, 3.0 + scene.len() as f64);
        RawView {
            dataset: "fake",
            scene: scene.to_owned(),
            frame_id: format!("{f:04}"),
            rgb: RgbImage { bytes, encoding },
            width: W,
            height: H,
            depth_source: if depth.is_some() { DepthSource::Dataset } else { DepthSource::None },
            depth,
            intrinsics: Intrinsics::new(20.0 + f as f64 * 0.1, 21.5, 11.5, 7.25).unwrap(),
            world_from_cam: WorldFromCam::from_rt(&m, &t).unwrap(),
            metric: true,
            has_depth: true,
            source: root.join(scene).join(format!("{f:04}.{ext}")),
        }
    }
}

impl Adapter for Fake {
    fn name(&self) -> &'static str {
        "fake"
    }
    fn description(&self) -> &'static str {
        "in-test fake adapter"
    }
    fn metric(&self) -> bool {
        true
    }
    fn has_depth(&self) -> bool {
        true
    }
    fn list_scenes(&self, root: &Path, _: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        if !root.is_dir() {
            return Err(AdapterError::Incompatible {
                dataset: "fake",
                root: root.to_path_buf(),
                reason: "not a directory".into(),
            });
        }
        let mut v: Vec<SceneRef> = self
            .scenes
            .iter()
            .map(|s| SceneRef { dataset: "fake", name: s.name.clone(), root: root.to_path_buf() })
            .collect();
        v.sort();
        Ok(v)
    }
    fn read_scene(
        &self,
        scene: &SceneRef,
        _: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        std::thread::sleep(std::time::Duration::from_millis(self.delay_ms));
        let s = self.scenes.iter().find(|s| s.name == scene.name).unwrap();
        if s.bad {
            return Err(AdapterError::Missing {
                path: scene.root.join(&s.name).join("cameras.txt"),
                what: "fake camera file",
            });
        }
        let order = s.order.clone().unwrap_or_else(|| (0..s.frames).collect());
        for (k, &f) in order.iter().enumerate() {
            if s.fail_after == Some(k) {
                return Err(AdapterError::Missing {
                    path: scene.root.join(&s.name).join(format!("{f:04}.png")),
                    what: "fake frame file",
                });
            }
            let item = if s.skip_frames.contains(&f) {
                SceneItem::Skipped(Skip {
                    scene: s.name.clone(),
                    frame_id: Some(format!("{f:04}")),
                    path: scene.root.join(&s.name).join(format!("{f:04}.png")),
                    reason: "missing_image",
                    detail: "no such file".into(),
                })
            } else {
                SceneItem::View(Box::new(self.view(&scene.root, &s.name, f)))
            };
            if sink.send(item) == ControlFlow::Break(()) {
                break;
            }
        }
        Ok(())
    }
}

/// Options for tests: no fsync, no progress bar.
pub fn opts(root: &Path, out: &Path, threads: usize) -> IngestOptions {
    let mut o = IngestOptions::new(root, out);
    o.threads = threads;
    o.fsync = false;
    o
}

/// Every file of a directory with its bytes.
pub fn dir_bytes(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut m = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        m.insert(e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap());
    }
    m
}

pub fn tmp() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("raw");
    std::fs::create_dir_all(&root).unwrap();
    let out = d.path().join("store");
    (d, root, out)
}
