#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Corruption, determinism, resumption, partitions and the aspect-ratio policy.

mod common;

use std::path::Path;

use geloc_core::Bucket;
use geloc_corr3d2d::DepthTestConfig;
use geloc_shard::{ShardError, ShardReader};
use geloc_train::synthetic::SynthSource;
use geloc_train::{build, partition_of, CoverPolicy, PairBatch, TrainError, TrainSet, SHORT_SIDES};

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect();
    v.sort();
    v
}

#[test]
fn corrupted_record_names_shard_and_record() {
    let f = common::fixture();
    let tmp = tempfile::tempdir().unwrap();
    copy_dir(&f.dir, tmp.path());
    let shard = tmp.path().join("train-00001.gshd");
    let r = ShardReader::open(&shard).unwrap();
    let e = r.entry(1).unwrap();
    let key = r.key(1).unwrap().to_owned();
    drop(r);
    let mut bytes = std::fs::read(&shard).unwrap();
    // Flip a byte in the middle of record 1 (its JPEG payload).
    bytes[(e.offset + e.length / 2) as usize] ^= 0x40;
    std::fs::write(&shard, &bytes).unwrap();
    let set = TrainSet::open(tmp.path().join("manifest.json")).unwrap();
    let id = set.id_of(&key).unwrap();
    let err = set.view(id, 384).unwrap_err();
    match &err {
        TrainError::Shard(ShardError::ChecksumMismatch { shard: s, record }) => {
            assert_eq!(s, &shard);
            assert_eq!(*record, 1);
        }
        other => panic!("expected a checksum error, got {other}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("train-00001.gshd") && msg.contains("record 1"), "{msg}");
    // The batch reader raises the same error; other views still read.
    let mut batch = PairBatch::new(384, 2).unwrap();
    let other = (0..set.len()).find(|&i| i != id).unwrap();
    let cfg = DepthTestConfig::default();
    assert!(matches!(
        set.read_pairs(&[(other, id)], &cfg, &mut batch),
        Err(TrainError::Shard(ShardError::ChecksumMismatch { .. }))
    ));
    set.view(other, 384).unwrap();
}

#[test]
fn builds_are_deterministic_and_resume_after_an_interruption() {
    let f = common::fixture();
    let tmp = tempfile::tempdir().unwrap();
    let again = tmp.path().join("again");
    let s = build(&f.source, &f.pairs, &again, &common::opts()).unwrap();
    assert!(s.manifest.shards.len() >= 3, "want several shards, got {}", s.manifest.shards.len());
    let want = files(&f.dir);
    assert_eq!(files(&again), want);
    // Interrupt: drop the manifest and the last shard, leave a partial temporary file.
    let last = s.manifest.shards.last().unwrap().file.clone();
    std::fs::remove_file(again.join("manifest.json")).unwrap();
    std::fs::remove_file(again.join(&last)).unwrap();
    std::fs::write(again.join(format!("{last}.tmp")), b"partial").unwrap();
    let r = build(&f.source, &f.pairs, &again, &common::opts()).unwrap();
    let kept: u64 =
        s.manifest.shards[..s.manifest.shards.len() - 1].iter().map(|x| x.records).sum();
    assert_eq!(r.views_resumed, kept);
    assert_eq!(r.views_written + r.views_resumed, s.views_written);
    assert_eq!(files(&again), want);
    // Different input (a kept view no longer requested first) is refused, not mixed.
    let mut fewer = f.pairs.clone();
    fewer.0.remove(0);
    std::fs::remove_file(again.join("manifest.json")).unwrap();
    assert!(matches!(
        build(&f.source, &fewer, &again, &common::opts()),
        Err(TrainError::Resume { .. }) | Err(TrainError::Shard(ShardError::ResumeMismatch { .. }))
    ));
}

#[test]
fn partitions_split_by_scene_and_cover_everything() {
    let f = common::fixture();
    let full = TrainSet::open(f.dir.join("manifest.json")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut seen = Vec::new();
    for i in 0..3u64 {
        let mut o = common::opts();
        o.partition = (i, 3);
        let dir = tmp.path().join(format!("p{i}"));
        build(&f.source, &f.pairs, &dir, &o).unwrap();
        let set = TrainSet::open(dir.join("manifest.json")).unwrap();
        for id in 0..set.len() {
            let info = set.info(id).unwrap();
            let scene = format!("{}/{}", info.meta.dataset, info.meta.scene);
            assert_eq!(partition_of(&scene, 3), i);
            // Same record bytes as the single-machine build.
            let a = set.shard_set().get(id).unwrap().stored_bytes().to_vec();
            let b = full
                .shard_set()
                .get(full.id_of(&info.key).unwrap())
                .unwrap()
                .stored_bytes()
                .to_vec();
            assert_eq!(a, b);
            seen.push(info.key);
        }
    }
    seen.sort();
    let mut all: Vec<String> = (0..full.len()).map(|i| full.info(i).unwrap().key).collect();
    all.sort();
    assert_eq!(seen, all);
    let mut o = common::opts();
    o.partition = (3, 3);
    assert!(build(&f.source, &f.pairs, &tmp.path().join("bad"), &o).is_err());
}

#[test]
fn not_served_policy_drops_buckets_that_need_large_crops() {
    let source = SynthSource {
        scenes: vec![common::scene("d", "s", geloc_synth::Rig::Orbit, 320, 240, 9, true)],
    };
    let pairs = source.chain_pairs(1, &SHORT_SIDES);
    let tmp = tempfile::tempdir().unwrap();
    let mut o = common::opts();
    o.policy = CoverPolicy::NotServed { max_discard: 0.2 };
    let s = build(&source, &pairs, tmp.path(), &o).unwrap();
    // 4:3 views: 384 (no crop) and 336 (12.5 % cropped) are served; 288, 256, 160 are not.
    assert_eq!(s.pair_buckets_dropped, 2 * 3);
    let set = TrainSet::open(tmp.path().join("manifest.json")).unwrap();
    let info = set.info(0).unwrap();
    assert_eq!(info.served, vec![384, 336]);
    match set.view(0, 160) {
        Err(TrainError::NotServed { bucket, .. }) => assert_eq!(bucket, Bucket::L512x160),
        other => panic!("expected NotServed, got {other:?}"),
    }
    set.view(0, 336).unwrap();
    // Default policy: every bucket served.
    let tmp2 = tempfile::tempdir().unwrap();
    let s2 = build(&source, &pairs, tmp2.path(), &common::opts()).unwrap();
    assert_eq!(s2.pair_buckets_dropped, 0);
    assert_eq!(
        TrainSet::open(tmp2.path().join("manifest.json")).unwrap().info(0).unwrap().served,
        SHORT_SIDES.to_vec()
    );
}
