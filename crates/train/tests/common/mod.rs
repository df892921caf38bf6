//! Shared fixture: synthetic scenes (landscape 4:3, landscape 16:9, portrait, no depth) built
//! once into a training-shard set, plus independent ground truth from the scenes.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use geloc_core::resolution::{plan_crop_resize, CropBox};
use geloc_core::{Bucket, Intrinsics};
use geloc_synth::{Rig, Scene, SceneSpec};
use geloc_train::synthetic::{SynthPairs, SynthScene, SynthSource};
use geloc_train::{build, BuildOptions, SHORT_SIDES};

pub struct Fixture {
    pub source: SynthSource,
    pub pairs: SynthPairs,
    pub dir: PathBuf,
}

pub fn scene(
    dataset: &str,
    name: &str,
    rig: Rig,
    w: usize,
    h: usize,
    seed: u64,
    depth: bool,
) -> SynthScene {
    let data = Scene::generate(&SceneSpec::new(rig, 3, w, h, seed)).unwrap();
    SynthScene {
        dataset: dataset.into(),
        scene: name.into(),
        data,
        has_depth: depth,
        metric: depth,
    }
}

pub fn source() -> SynthSource {
    SynthSource {
        scenes: vec![
            scene("orbitset", "s43", Rig::Orbit, 640, 480, 1, true),
            scene("indoorset", "wide", Rig::Indoor, 640, 360, 2, true),
            scene("scatter", "tall", Rig::Scattered, 360, 600, 3, true),
            scene("re10k", "walk", Rig::Walk, 480, 270, 4, false),
        ],
    }
}

pub fn opts() -> BuildOptions {
    let mut o = BuildOptions::default();
    o.set.target_shard_bytes = 400_000;
    o.set.fsync = false;
    o
}

pub fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let source = source();
        let pairs = source.chain_pairs(1, &SHORT_SIDES);
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("train-fixture");
        let _ = std::fs::remove_dir_all(&dir);
        build(&source, &pairs, &dir, &opts()).unwrap();
        Fixture { source, pairs, dir }
    })
}

/// Independent geometry of a delivered view: source pixel-centre coordinate of delivered
/// pixel (u, v), written from the documented rule (DUSt3R plan, then the grid-aligned crop).
pub struct Truth {
    pub scene: &'static SynthScene,
    pub frame: usize,
    pub k_src: Intrinsics,
    pub pp: CropBox,
    pub scale: f64,
    pub final_crop: CropBox,
    pub bucket_left: usize,
    pub bucket_top: usize,
    pub bucket: Bucket,
}

impl Truth {
    pub fn new(f: &'static Fixture, key: &str, short: usize) -> Truth {
        let (sc, frame) = f.source.locate(key).unwrap();
        let spec = sc.data.spec();
        let k_src = sc.data.view(frame).unwrap().intrinsics;
        let (w, h) = (spec.width, spec.height);
        // Orientation from the principal-point crop (DUSt3R: portrait when H > 1.1 W).
        let portrait = h as f64 > 1.1 * w as f64;
        let largest = 384; // every fixture pair serves all buckets
        let plan = plan_crop_resize(w, h, &k_src, (512, largest), false, 0).unwrap();
        let (cw, ch) = plan.output_size();
        assert_eq!((cw.max(ch), cw.min(ch)), (512, largest));
        assert_eq!(ch > cw, portrait);
        let bucket = Bucket::LANDSCAPE.into_iter().find(|b| b.short_side() == short).unwrap();
        let bucket = if portrait { bucket.transposed() } else { bucket };
        // Documented crop rule: floor((S - s) / 2 / 8) * 8 on the short axis, 0 on the long one.
        let off = |m: usize| m / 2 / 8 * 8;
        Truth {
            scene: sc,
            frame,
            k_src,
            pp: plan.pp_crop,
            scale: plan.rescale.scale,
            final_crop: plan.final_crop,
            bucket_left: off(cw - bucket.width()),
            bucket_top: off(ch - bucket.height()),
            bucket,
        }
    }

    /// Source pixel-centre coordinate of delivered pixel (u, v): crop offsets, then the
    /// rescale `x_src = (x + 0.5 + o) / s - 0.5` with o the half floor remainder, then pp crop.
    pub fn to_source(&self, u: f64, v: f64) -> (f64, f64) {
        let x = u + (self.bucket_left + self.final_crop.left) as f64;
        let y = v + (self.bucket_top + self.final_crop.top) as f64;
        let (pw, ph) = (self.pp.width as f64, self.pp.height as f64);
        let ox = 0.5 * (pw * self.scale - (pw * self.scale).floor());
        let oy = 0.5 * (ph * self.scale - (ph * self.scale).floor());
        (
            (x + 0.5 + ox) / self.scale - 0.5 + self.pp.left as f64,
            (y + 0.5 + oy) / self.scale - 0.5 + self.pp.top as f64,
        )
    }

    /// Ground-truth z-depth for delivered pixel (u, v): the scene's analytic depth at the
    /// centre of the nearest source pixel (the documented nearest-neighbour resampling).
    pub fn depth(&self, u: f64, v: f64) -> Option<f64> {
        let spec = self.scene.data.spec();
        let (x, y) = self.to_source(u, v);
        let px = (x + 0.5).floor().clamp(0.0, (spec.width - 1) as f64);
        let py = (y + 0.5).floor().clamp(0.0, (spec.height - 1) as f64);
        self.scene.data.depth_at(self.frame, px, py).unwrap().filter(|&z| z >= 1e-3)
    }
}
