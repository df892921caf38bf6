#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Synthetic frames -> geloc-ingest view stores (PNG, lossless) -> `StoreViews` -> build: the
//! training shards are byte-identical to a build straight from the synthetic scenes.

mod common;

use std::path::Path;

use geloc_ingest::adapter::{DepthSource, RawView, RgbImage};
use geloc_ingest::formats::image_size::ImageEncoding;
use geloc_ingest::store::writer::config_hash;
use geloc_ingest::store::ViewStoreReader;
use geloc_ingest::store::{
    encode_view, RgbPolicy, StoreMeta, StoreOptions, ViewStoreWriter, STORE_FORMAT,
    VIEW_SCHEMA_NAME,
};
use geloc_shard::ReadOptions;
use geloc_train::store_source::{StoreViews, StreamingStore};
use geloc_train::synthetic::{SynthScene, SynthSource};
use geloc_train::{build, TrainSet, SHORT_SIDES};

fn png(rgb: &[u8], w: usize, h: usize) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(rgb, w as u32, h as u32, image::ExtendedColorType::Rgb8)
        .unwrap();
    out
}

use image::ImageEncoder;

fn write_store(dir: &Path, dataset: &'static str, scenes: &[&SynthScene]) {
    write_store_with(dir, dataset, scenes, StoreOptions::default().target_shard_bytes);
}

fn write_store_with(dir: &Path, dataset: &'static str, scenes: &[&SynthScene], shard_bytes: u64) {
    let opts = StoreOptions { rgb: RgbPolicy::Source, target_shard_bytes: shard_bytes };
    let mut w = ViewStoreWriter::create(dir, &opts, false).unwrap();
    let params = serde_json::json!({});
    for sc in scenes {
        for i in 0..sc.data.len() {
            let f = sc.data.render_frame(i).unwrap();
            let raw = RawView {
                dataset,
                scene: sc.scene.clone(),
                frame_id: format!("{i:06}"),
                rgb: RgbImage {
                    bytes: png(&f.rgb, f.width, f.height),
                    encoding: ImageEncoding::Png,
                },
                width: f.width as u32,
                height: f.height as u32,
                depth: sc.has_depth.then_some(f.depth),
                depth_source: if sc.has_depth { DepthSource::Dataset } else { DepthSource::None },
                intrinsics: f.intrinsics,
                world_from_cam: f.world_from_cam,
                metric: sc.metric,
                has_depth: sc.has_depth,
                source: dir.join("x.png"),
            };
            w.push(&encode_view(&raw, dir, opts.rgb, &params).unwrap()).unwrap();
        }
    }
    let config = serde_json::json!({});
    let meta = StoreMeta {
        format: STORE_FORMAT.into(),
        version: 1,
        schema: VIEW_SCHEMA_NAME.into(),
        dataset: dataset.into(),
        description: "synthetic".into(),
        metric: scenes[0].metric,
        has_depth: scenes[0].has_depth,
        manifest: None,
        config_xxh3: config_hash(&config),
        config,
        views: 0,
        scenes: Vec::new(),
        skipped: Default::default(),
    };
    w.finish(meta, |_| None, false).unwrap();
}

#[test]
fn build_from_view_stores_equals_build_from_the_scenes() {
    let source = SynthSource {
        scenes: vec![
            common::scene("orbitset", "s43", geloc_synth::Rig::Orbit, 320, 240, 1, true),
            common::scene("re10k", "walk", geloc_synth::Rig::Walk, 240, 320, 4, false),
        ],
    };
    let tmp = tempfile::tempdir().unwrap();
    write_store(&tmp.path().join("st-orbit"), "orbitset", &[&source.scenes[0]]);
    write_store(&tmp.path().join("st-re10k"), "re10k", &[&source.scenes[1]]);
    let stores =
        StoreViews::open(&[tmp.path().join("st-re10k"), tmp.path().join("st-orbit")]).unwrap();
    assert_eq!(stores.datasets(), vec!["orbitset", "re10k"]);
    let pairs = source.chain_pairs(1, &SHORT_SIDES);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    build(&stores, &pairs, &a, &common::opts()).unwrap();
    build(&source, &pairs, &b, &common::opts()).unwrap();
    let sa = TrainSet::open(a.join("manifest.json")).unwrap();
    let sb = TrainSet::open(b.join("manifest.json")).unwrap();
    assert_eq!(sa.len(), 6);
    assert_eq!(sa.shard_set().manifest(), sb.shard_set().manifest());
    assert!(!sa.info(sa.id_of("re10k/walk/000001").unwrap()).unwrap().has_depth);
    // A key of a dataset without a store is a typed error naming the key.
    let mut bad = pairs.clone();
    bad.0[0].a = "nodata/x/000000".into();
    let err = build(&stores, &bad, &tmp.path().join("c"), &common::opts()).unwrap_err();
    assert!(err.to_string().contains("nodata/x/000000"), "{err}");
}

/// The streaming store reads the same views as the whole-store reader, drops its shard
/// mappings once `release_bytes` were read (1 byte: after every read) and otherwise keeps
/// the shards it opened; keys are looked up inside their scene only.
#[test]
fn streaming_store_reads_the_same_views_and_drops_its_mappings() {
    let a = common::scene("orbitset", "s43", geloc_synth::Rig::Orbit, 320, 240, 1, true);
    let b = common::scene("orbitset", "t44", geloc_synth::Rig::Orbit, 320, 240, 2, true);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("st");
    write_store_with(&dir, "orbitset", &[&a, &b], 150_000);
    let whole = ViewStoreReader::open(&dir).unwrap();
    let shards = whole.shard_set().shards().len();
    assert!(shards >= 2, "the store rolls over ({shards} shards)");
    let s = StreamingStore::open_with(&dir, ReadOptions::default(), 1).unwrap();
    assert_eq!(s.mapped_shards(), 0, "nothing mapped at open");
    for id in 0..whole.len() {
        let (x, y) = (whole.view(id).unwrap(), s.view(id).unwrap());
        assert_eq!(
            (&x.key, &x.rgb, x.world_from_cam_matrix),
            (&y.key, &y.rgb, y.world_from_cam_matrix)
        );
        assert_eq!(x.depth.map(|d| d.data().to_vec()), y.depth.map(|d| d.data().to_vec()));
        assert_eq!(s.mapped_shards(), 0, "released after the read");
        assert_eq!(s.find(&x.key).unwrap(), Some(id));
    }
    let keep = StreamingStore::open_with(&dir, ReadOptions::default(), u64::MAX).unwrap();
    for id in 0..keep.len() {
        keep.view(id).unwrap();
    }
    assert_eq!(keep.mapped_shards(), shards, "no release below the threshold");
    assert_eq!(keep.find("orbitset/s43/999999").unwrap(), None);
    assert_eq!(keep.find("orbitset/nope/000000").unwrap(), None);
    assert_eq!(keep.find("other/s43/000000").unwrap(), None);
    assert_eq!(keep.scene_views("t44").unwrap().count(), b.data.len());
}
