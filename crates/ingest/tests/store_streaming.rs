#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Views stream to the store while their scene is read: frame-id order is enforced as views
//! arrive (a repeated id is `duplicate_frame_id`, an id below the previous one
//! `frame_out_of_order`; both counted, the views around them kept), and a scene that fails
//! part-way keeps the views delivered before the failure (a scene skip in the log), with the
//! same bytes on 1 and 2 threads; a Waymo segment cut in the middle of a record keeps the
//! frames of the records before the cut, whatever the thread count.

mod store_support;

use std::path::Path;

use geloc_ingest::ingest_log::{IngestLog, SkipKind, INGEST_LOG_NAME};
use geloc_ingest::run::ingest;
use geloc_ingest::store::ViewStoreReader;
use geloc_layouts::LayoutSpec;
use store_support::{dir_bytes, opts, tmp, Fake, FakeScene};

fn log_of(out: &Path) -> IngestLog {
    serde_json::from_slice(&std::fs::read(out.join(INGEST_LOG_NAME)).unwrap()).unwrap()
}

fn frame_ids(out: &Path, scene: &str) -> Vec<String> {
    let r = ViewStoreReader::open(out).unwrap();
    r.scene_views(scene).unwrap().map(|v| v.unwrap().frame_id).collect()
}

#[test]
fn order_is_enforced_as_views_arrive() {
    let (_d, root, out) = tmp();
    let mut s = FakeScene::new("a", 5);
    s.order = Some(vec![0, 2, 1, 2, 3, 4]);
    let fake = Fake::new(vec![s, FakeScene::new("b", 2)]);
    let rep = ingest(&fake, &opts(&root, &out, 2)).unwrap();
    assert_eq!(rep.meta.views, 4 + 2);
    assert_eq!(frame_ids(&out, "a"), ["0000", "0002", "0003", "0004"]);
    let log = log_of(&out);
    let reasons: Vec<(&str, Option<&str>)> =
        log.skips.iter().map(|e| (e.reason.as_str(), e.frame_id.as_deref())).collect();
    assert_eq!(
        reasons,
        [("frame_out_of_order", Some("0001")), ("duplicate_frame_id", Some("0002"))]
    );
    assert!(log.skips.iter().all(|e| e.scene == "a" && e.kind == SkipKind::Frame));
}

#[test]
fn a_scene_failing_part_way_keeps_what_it_delivered() {
    let mut stores = Vec::new();
    let (_d, root, out1) = tmp();
    for threads in [1, 2] {
        let out = out1.with_file_name(format!("store{threads}"));
        // 20 frames: more than one streamed part of the scene precedes the failure.
        let mut s = FakeScene::new("b", 30);
        s.fail_after = Some(20);
        s.skip_frames = vec![3];
        let fake = Fake::new(vec![FakeScene::new("a", 3), s, FakeScene::new("c", 2)]);
        let rep = ingest(&fake, &opts(&root, &out, threads)).unwrap();
        assert_eq!(rep.meta.views, 3 + 19 + 2, "{threads} threads");
        let ids = frame_ids(&out, "b");
        let want: Vec<String> = (0..20).filter(|f| *f != 3).map(|f| format!("{f:04}")).collect();
        assert_eq!(ids, want);
        let log = log_of(&out);
        let b = &log.scenes["b"];
        assert!(b.scene_skipped && b.views == 19 && b.skipped_frames == 1, "{b:?}");
        let scene_skip = log.skips.iter().find(|e| e.kind == SkipKind::Scene).unwrap();
        assert_eq!(scene_skip.scene, "b");
        assert!(scene_skip.file.ends_with("0020.png"), "{scene_skip:?}");
        stores.push(dir_bytes(&out));
    }
    assert!(stores[0] == stores[1], "1 and 2 threads write the same store");
}

#[test]
fn a_waymo_segment_cut_mid_record_keeps_the_records_before() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("raw");
    // (The writer's `frames` counts views: 60 are 12 records of five cameras.)
    let spec = LayoutSpec { scenes: 1, frames: 60, width: Some(96), height: Some(64), seed: 4 };
    geloc_layouts::get("waymo").unwrap().write(&spec, &root).unwrap();
    let seg = walk_tfrecords(&root);
    assert_eq!(seg.len(), 1);
    // Cut in the middle of record 7 (records are length-prefixed: u64 length, u32 CRC,
    // data, u32 CRC).
    let bytes = std::fs::read(&seg[0]).unwrap();
    let mut at = 0usize;
    for _ in 0..7 {
        let len = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
        at += 8 + 4 + len + 4;
    }
    std::fs::write(&seg[0], &bytes[..at + 100]).unwrap();
    let mut stores = Vec::new();
    for threads in [1, 3] {
        let out = d.path().join(format!("store{threads}"));
        let mut o = opts(&root, &out, threads);
        o.scenes_in_flight = 1;
        let ad = geloc_ingest::adapter::Registry::builtin().get("waymo").unwrap();
        let rep = ingest(ad, &o).unwrap();
        assert_eq!(rep.meta.views, 7 * 5, "{threads} threads: the five cameras of 7 records");
        let log = log_of(&out);
        let e = log.skips.iter().find(|e| e.kind == SkipKind::Scene).unwrap();
        assert!(e.detail.contains("truncated") || e.detail.contains("record 7"), "{e:?}");
        stores.push(dir_bytes(&out));
    }
    assert!(stores[0] == stores[1], "1 and 3 threads write the same store");
}

fn walk_tfrecords(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk_tfrecords(&p));
        } else if p.extension().is_some_and(|x| x == "tfrecord") {
            out.push(p);
        }
    }
    out.sort();
    out
}
