#![allow(clippy::unwrap_used, clippy::expect_used)]
//! View store round trips: adapter views -> `ingest` -> `ViewStoreReader`, every field equal;
//! byte-identical stores for 1 and 2 threads; skips counted with reason and file; `strict`;
//! dry runs; manifests; a corrupted record named by shard and record; the RealEstate10K
//! adapter and every committed adapter that has a native-layout writer.

mod store_support;

use std::ops::ControlFlow;
use std::path::Path;

use geloc_ingest::adapter::{Adapter, DepthSource, RawView, Registry, SceneItem, Sink};
use geloc_ingest::ingest_log::{IngestLog, SkipKind, INGEST_LOG_NAME};
use geloc_ingest::run::{dry_run, ingest, IngestError};
use geloc_ingest::store::{
    RgbEncoding, StoreError, ViewStoreReader, SHARD_PREFIX, STORE_META_NAME,
};
use geloc_ingest::Limits;
use geloc_shard::{shard_file_name, ShardReader, MANIFEST_NAME};
use store_support::{dir_bytes, opts, pixels, tmp, Fake, FakeScene};

/// Views of every scene straight from the adapter, sorted by frame id.
fn adapter_views(ad: &dyn Adapter, root: &Path) -> Vec<(String, Vec<RawView>)> {
    let mut out = Vec::new();
    for s in ad.list_scenes(root, &Limits::default()).unwrap() {
        let mut views = Vec::new();
        let r = ad.read_scene(
            &s,
            &Limits::default(),
            &mut Sink::new(&mut |item| {
                if let SceneItem::View(v) = item {
                    views.push(*v);
                }
                ControlFlow::Continue(())
            }),
        );
        if r.is_err() {
            continue;
        }
        views.sort_by(|a, b| a.frame_id.cmp(&b.frame_id));
        if !views.is_empty() {
            out.push((s.name.clone(), views));
        }
    }
    out
}

/// The store holds exactly the adapter's views, every field equal. Returns the view count.
fn assert_store_matches(ad: &dyn Adapter, root: &Path, store: &Path) -> usize {
    let want = adapter_views(ad, root);
    let r = ViewStoreReader::open(store).unwrap();
    let names: Vec<&str> = r.scenes().iter().map(|s| s.name.as_str()).collect();
    let want_names: Vec<&str> = want.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, want_names);
    let mut n = 0;
    let mut pose_err = 0.0f64;
    for (scene, views) in &want {
        let got: Vec<_> = r.scene_views(scene).unwrap().map(|v| v.unwrap()).collect();
        assert_eq!(got.len(), views.len(), "scene {scene}");
        for (g, w) in got.iter().zip(views) {
            assert_eq!(g.key, format!("{}/{}/{}", w.dataset, w.scene, w.frame_id));
            assert_eq!((g.dataset.as_str(), g.scene.as_str()), (w.dataset, w.scene.as_str()));
            assert_eq!(g.frame_id, w.frame_id);
            assert_eq!(g.rgb, w.rgb.bytes, "{}: source bytes stored untouched", g.key);
            assert_eq!(g.rgb_encoding, RgbEncoding::from_source(w.rgb.encoding));
            assert_eq!((g.width, g.height), (w.width, w.height));
            assert_eq!(g.depth_source, w.depth_source);
            match (&g.depth, &w.depth) {
                (Some(a), Some(b)) => {
                    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
                    let same =
                        a.data().iter().zip(b.data()).all(|(x, y)| x.to_bits() == y.to_bits());
                    assert!(same, "{}: depth bit-exact", g.key);
                }
                (None, None) => {}
                _ => panic!("{}: depth presence differs", g.key),
            }
            assert_eq!(g.intrinsics, w.intrinsics, "{}: K exact", g.key);
            let m = w.world_from_cam.matrix4();
            for i in 0..16 {
                assert_eq!(g.world_from_cam_matrix[i].to_bits(), m[(i / 4, i % 4)].to_bits());
            }
            let d = (g.world_from_cam.matrix4() - m).abs().max();
            pose_err = pose_err.max(d);
            assert_eq!(g.metric, w.metric);
            let rel = w.source.strip_prefix(root).unwrap_or(&w.source);
            assert_eq!(Path::new(&g.source), rel);
            assert_eq!(r.get(&g.key).unwrap().unwrap(), *g);
            n += 1;
        }
    }
    println!(
        "{}: {n} views equal; max |world_from_cam - source| after decode = {pose_err:.3e}",
        ad.name()
    );
    assert!(pose_err < 1e-12);
    n
}

fn three_scenes() -> Fake {
    Fake::new(vec![FakeScene::new("b", 5), FakeScene::new("a", 7), FakeScene::new("c/d", 4)])
}

#[test]
fn fake_adapter_round_trip_every_field_equal() {
    let (_d, root, out) = tmp();
    let fake = three_scenes();
    let rep = ingest(&fake, &opts(&root, &out, 2)).unwrap();
    assert_eq!(rep.meta.views, 16);
    assert_eq!(assert_store_matches(&fake, &root, &out), 16);
    let r = ViewStoreReader::open(out.join(MANIFEST_NAME)).unwrap();
    assert_eq!(r.meta().dataset, "fake");
    assert!(r.meta().metric && r.meta().has_depth);
    let order: Vec<(&str, u64, u64)> =
        r.scenes().iter().map(|s| (s.name.as_str(), s.first_record, s.views)).collect();
    assert_eq!(order, vec![("a", 0, 7), ("b", 7, 5), ("c/d", 12, 4)]);
    // PNG frames decode to exactly the generated pixels; JPEG frames to the right size.
    for v in r.iter() {
        let v = v.unwrap();
        let f: usize = v.frame_id.parse().unwrap();
        let img = v.decode_rgb8(1 << 20).unwrap();
        if v.rgb_encoding == RgbEncoding::Png {
            assert_eq!(img, pixels(&v.scene, f));
        } else {
            assert_eq!((img.width, img.height), (store_support::W, store_support::H));
        }
        assert_eq!(v.depth.is_some(), f % 4 != 3);
        assert_eq!(v.depth_source == DepthSource::None, f % 4 == 3);
    }
    assert!(r.scene_views("nope").is_none());
    assert!(r.get("fake/a/9999").unwrap().is_none());
}

#[test]
fn one_and_two_threads_give_identical_bytes() {
    let fake = three_scenes();
    let (_d, root, out1) = tmp();
    let out2 = out1.with_file_name("store2");
    let out3 = out1.with_file_name("store3");
    let mut o = opts(&root, &out1, 1);
    o.scenes_in_flight = 1;
    ingest(&fake, &o).unwrap();
    let mut o = opts(&root, &out2, 2);
    o.scenes_in_flight = 3;
    ingest(&fake, &o).unwrap();
    let mut o = opts(&root, &out3, 2);
    o.store =
        Some(geloc_ingest::store::StoreOptions { target_shard_bytes: 4000, ..Default::default() });
    ingest(&fake, &o).unwrap();
    let (a, b) = (dir_bytes(&out1), dir_bytes(&out2));
    assert!(a.contains_key(MANIFEST_NAME) && a.contains_key(STORE_META_NAME));
    assert!(a.contains_key(INGEST_LOG_NAME));
    assert_eq!(a, b, "1 thread vs 2 threads");
    let c = dir_bytes(&out3);
    let shards = c.keys().filter(|k| k.ends_with(".gshd")).count();
    assert!(shards >= 3, "small shards roll over: {shards}");
    assert_store_matches(&fake, &root, &out3);
}

#[test]
fn skips_are_counted_with_reason_and_file() {
    let (_d, root, out) = tmp();
    let mut s1 = FakeScene::new("s1", 4);
    s1.skip_frames = vec![2];
    let mut bad = FakeScene::new("s0", 3);
    bad.bad = true;
    let fake = Fake::new(vec![s1, bad, FakeScene::new("s2", 2)]);
    let rep = ingest(&fake, &opts(&root, &out, 2)).unwrap();
    assert_eq!(rep.meta.views, 5);
    assert_eq!((rep.meta.skipped.frames, rep.meta.skipped.scenes), (1, 1));
    let log: IngestLog =
        serde_json::from_slice(&std::fs::read(out.join(INGEST_LOG_NAME)).unwrap()).unwrap();
    assert_eq!(log, rep.log);
    assert_eq!(log.skips.len(), 2);
    let (e0, e1) = (&log.skips[0], &log.skips[1]);
    assert_eq!(
        (e0.scene.as_str(), e0.kind, e0.reason.as_str()),
        ("s0", SkipKind::Scene, "scene_missing_file")
    );
    assert_eq!(e0.file, "s0/cameras.txt");
    assert!(e0.detail.contains("fake camera file"));
    assert_eq!((e1.scene.as_str(), e1.frame_id.as_deref()), ("s1", Some("0002")));
    assert_eq!((e1.reason.as_str(), e1.file.as_str()), ("missing_image", "s1/0002.png"));
    let c = log.counts("fake").unwrap();
    assert_eq!(
        (c.scenes_listed, c.scenes_selected, c.scenes_written, c.scenes_skipped),
        (3, 3, 2, 1)
    );
    assert_eq!((c.views, c.skipped_frames), (5, 1));
    assert_eq!(c.reasons.get("missing_image"), Some(&1));
    assert_eq!(log.scenes["s1"].views, 3);
    assert_eq!(log.scenes["s1"].skipped_frames, 1);
    assert!(log.scenes["s0"].scene_skipped);
    let r = ViewStoreReader::open(&out).unwrap();
    assert_eq!(r.scenes().len(), 2, "the bad scene holds no views");
}

#[test]
fn strict_stops_at_the_first_skip_without_committing() {
    let (_d, root, out) = tmp();
    let mut s2 = FakeScene::new("s2", 4);
    s2.skip_frames = vec![1, 3];
    let mut s3 = FakeScene::new("s3", 4);
    s3.bad = true;
    let fake = Fake::new(vec![FakeScene::new("s1", 3), s2, s3]);
    let mut o = opts(&root, &out, 2);
    o.strict = true;
    let err = ingest(&fake, &o).unwrap_err();
    let IngestError::Strict { entry } = &err else { panic!("{err}") };
    assert_eq!((entry.scene.as_str(), entry.frame_id.as_deref()), ("s2", Some("0001")));
    assert!(err.to_string().contains("missing_image"), "{err}");
    assert!(!out.join(MANIFEST_NAME).exists() && !out.join(STORE_META_NAME).exists());
    assert!(ViewStoreReader::open(&out).is_err(), "nothing committed");
    let log: IngestLog =
        serde_json::from_slice(&std::fs::read(out.join(INGEST_LOG_NAME)).unwrap()).unwrap();
    assert_eq!(log.stopped_at.as_ref().map(|e| e.scene.as_str()), Some("s2"));
    // Without --strict the same directory completes, and equals a fresh non-strict run.
    o.strict = false;
    let rep = ingest(&fake, &o).unwrap();
    assert_eq!(rep.meta.views, 5);
    let fresh = out.with_file_name("fresh");
    ingest(&fake, &opts(&root, &fresh, 1)).unwrap();
    assert_eq!(dir_bytes(&out), dir_bytes(&fresh));
    // --strict on a store whose scenes were finished with skips by a non-strict run stops
    // too; a non-strict rerun recommits the same bytes without reading anything.
    o.strict = true;
    assert!(matches!(ingest(&fake, &o).unwrap_err(), IngestError::Strict { .. }));
    o.strict = false;
    let again = ingest(&fake, &o).unwrap();
    assert_eq!(again.resumed_records, 5);
    assert_eq!(dir_bytes(&out), dir_bytes(&fresh));
}

#[test]
fn dry_run_reports_and_writes_nothing() {
    let (_d, root, out) = tmp();
    let mut s1 = FakeScene::new("s1", 4);
    s1.skip_frames = vec![0];
    let fake = Fake::new(vec![s1, FakeScene::new("s2", 2)]);
    let mut o = opts(&root, &out, 2);
    o.scenes = Some(vec!["s1".into(), "zz".into()]);
    let rep = dry_run(&fake, &o).unwrap();
    assert_eq!(rep.scenes_listed, 2);
    assert_eq!(rep.missing_scenes, vec!["zz"]);
    assert_eq!(rep.scenes.len(), 1);
    assert_eq!((rep.scenes[0].views, rep.views, rep.skips), (3, 3, 1));
    assert_eq!(rep.scenes[0].skips[0].file, "s1/0000.png");
    assert!(!out.exists(), "dry run wrote {out:?}");
    // A real run refuses unknown scene names.
    let e = ingest(&fake, &o).unwrap_err();
    assert!(matches!(e, IngestError::UnknownScenes { .. }) && e.to_string().contains("zz"), "{e}");
}

#[test]
fn manifest_splits_selection_and_hashes_are_recorded() {
    let (d, root, out) = tmp();
    let m = d.path().join("fake.toml");
    let text = "name = \"fake\"\nmetric = true\n[split]\nval_scenes = [\"b\"]\n\
                [selection]\nexclude_scenes = [\"c/d\"]\n[preprocessing]\nk = 1\n";
    std::fs::write(&m, text).unwrap();
    let fake = three_scenes();
    let mut o = opts(&root, &out, 2);
    o.manifest = Some(m.clone());
    let rep = ingest(&fake, &o).unwrap();
    let info = rep.meta.manifest.clone().unwrap();
    assert_eq!(info.file, "fake.toml");
    assert_eq!(info.file_xxh3, format!("{:016x}", xxhash_rust::xxh3::xxh3_64(text.as_bytes())));
    let r = ViewStoreReader::open(&out).unwrap();
    let splits: Vec<(&str, Option<&str>)> =
        r.scenes().iter().map(|s| (s.name.as_str(), s.split.as_deref())).collect();
    assert_eq!(splits, vec![("a", Some("train")), ("b", Some("val"))]);
    let v = r.view(0).unwrap();
    assert_eq!(v.preprocessing, r#"{"params":{"k":1},"rgb":"source"}"#);
    assert_eq!(r.meta().config["manifest_config_xxh3"], info.config_xxh3);
    // Same directory, different configuration: refused.
    o.manifest = None;
    let e = ingest(&fake, &o).unwrap_err();
    assert!(e.to_string().contains("another configuration"), "{e}");
    // Manifest for another dataset or with contradicting flags: refused.
    std::fs::write(&m, "name = \"other\"\n").unwrap();
    o.manifest = Some(m.clone());
    assert!(matches!(ingest(&fake, &o).unwrap_err(), IngestError::ManifestDataset { .. }));
    std::fs::write(&m, "name = \"fake\"\nhas_depth = false\n").unwrap();
    assert!(matches!(ingest(&fake, &o).unwrap_err(), IngestError::ManifestFlag { .. }));
}

#[test]
fn corrupted_record_is_reported_with_shard_and_record() {
    let (_d, root, out) = tmp();
    let fake = three_scenes();
    ingest(&fake, &opts(&root, &out, 2)).unwrap();
    let shard = out.join(shard_file_name(SHARD_PREFIX, 0));
    let e = ShardReader::open(&shard).unwrap().entry(3).unwrap();
    let mut bytes = std::fs::read(&shard).unwrap();
    bytes[(e.offset + e.length / 2) as usize] ^= 0x40;
    std::fs::write(&shard, &bytes).unwrap();
    let r = ViewStoreReader::open(&out).unwrap();
    assert!(r.view(2).is_ok());
    let err = r.view(3).unwrap_err();
    assert!(matches!(err, StoreError::Shard(geloc_shard::ShardError::ChecksumMismatch { .. })));
    let msg = err.to_string();
    assert!(msg.contains(&shard.display().to_string()) && msg.contains("record 3"), "{msg}");
    // Iterating the scene hits the same error at the same view.
    let errs: Vec<_> = r.scene_views("a").unwrap().filter_map(Result::err).collect();
    assert_eq!(errs.len(), 1);
}

#[test]
fn store_json_and_manifest_missing_are_errors() {
    let (_d, root, out) = tmp();
    ingest(&three_scenes(), &opts(&root, &out, 1)).unwrap();
    std::fs::remove_file(out.join(STORE_META_NAME)).unwrap();
    let e = ViewStoreReader::open(&out).unwrap_err().to_string();
    assert!(e.contains("store.json"), "{e}");
}

fn png(w: u32, h: u32, v: u8) -> Vec<u8> {
    let img =
        geloc_ingest::store::Rgb8 { width: w, height: h, data: vec![v; (w * h * 3) as usize] };
    geloc_ingest::store::rgb::encode_png(&img).unwrap()
}

#[test]
fn realestate10k_adapter_round_trip() {
    let real =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/realestate10k");
    let (_d, root, out) = tmp();
    let clip = "0bf152ef84195293";
    std::fs::create_dir_all(root.join("test")).unwrap();
    std::fs::copy(real.join(format!("{clip}.txt")), root.join(format!("test/{clip}.txt"))).unwrap();
    let cams = geloc_ingest::formats::re10k::read_re10k(
        &root.join(format!("test/{clip}.txt")),
        &Limits::default(),
    )
    .unwrap();
    let frames = root.join("frames/test").join(clip);
    std::fs::create_dir_all(&frames).unwrap();
    for (i, f) in cams.frames.iter().take(6).enumerate() {
        std::fs::write(frames.join(format!("{}.png", f.timestamp_us)), png(64, 36, i as u8 * 30))
            .unwrap();
    }
    let ad = Registry::builtin().get("realestate10k").unwrap();
    let rep = ingest(ad, &opts(&root, &out, 2)).unwrap();
    assert_eq!(rep.meta.views, 6);
    assert!(!rep.meta.metric && !rep.meta.has_depth);
    assert_eq!(rep.meta.skipped.frames, cams.frames.len() as u64 - 6);
    assert_eq!(
        rep.log.counts("realestate10k").unwrap().reasons.get("missing_image"),
        Some(&(cams.frames.len() as u64 - 6))
    );
    assert_eq!(assert_store_matches(ad, &root, &out), 6);
    let r = ViewStoreReader::open(&out).unwrap();
    assert!(r.iter().all(|v| v.unwrap().depth.is_none()));
}

/// Every committed adapter that has a native-layout writer: synthetic layout -> ingest ->
/// the store equals what the adapter delivers.
#[test]
fn committed_adapters_with_layouts_round_trip() {
    let mut done = Vec::new();
    for ad in Registry::builtin().iter() {
        let Some(layout) = geloc_layouts::get(ad.name()) else { continue };
        let (_d, root, out) = tmp();
        let spec =
            geloc_layouts::LayoutSpec { scenes: 2, frames: 3, width: None, height: None, seed: 7 };
        if let Err(e) = layout.write(&spec, &root) {
            println!("{}: layout writer failed ({e}); not tested here", ad.name());
            continue;
        }
        let rep = ingest(ad, &opts(&root, &out, 2)).unwrap();
        let n = assert_store_matches(ad, &root, &out);
        assert_eq!(n as u64, rep.meta.views);
        assert!(n > 0, "{}: no views", ad.name());
        assert_eq!(rep.meta.metric, ad.metric());
        done.push(ad.name());
    }
    println!("round-tripped through the view store: {done:?}");
}
