#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `ingest` with `partition = i/N` and [`merge_stores`]: the merged store (shards, manifest,
//! store.json, ingest log, journal) is byte-identical to an unpartitioned run, with skipped
//! frames and a bad scene; incomplete or mismatched partition sets are refused.

mod store_support;

use std::path::{Path, PathBuf};

use geloc_core::Partition;
use geloc_ingest::run::merge::merge_stores;
use geloc_ingest::run::{ingest, IngestError};
use geloc_ingest::store::{StoreOptions, ViewStoreReader};
use store_support::{dir_bytes, opts, Fake, FakeScene};

fn fake() -> Fake {
    let mut scenes: Vec<FakeScene> =
        (0..11).map(|i| FakeScene::new(&format!("scene{i:02}"), 3 + i % 3)).collect();
    scenes[4].skip_frames = vec![1];
    scenes[7].bad = true;
    Fake::new(scenes)
}

fn run(root: &Path, out: &Path, part: Partition) {
    let mut o = opts(root, out, 2);
    o.store = Some(StoreOptions { target_shard_bytes: 6000, ..StoreOptions::default() });
    o.partition = part;
    ingest(&fake(), &o).unwrap();
}

#[test]
fn merged_partitions_equal_the_single_run() {
    let (_d, root, single) = store_support::tmp();
    run(&root, &single, Partition::ALL);
    let want = dir_bytes(&single);
    assert!(want.keys().filter(|k| k.ends_with(".gshd")).count() > 2, "rollover exercised");
    for n in [1u64, 2, 3, 7] {
        let base = root.parent().unwrap().join(format!("n{n}"));
        let parts: Vec<PathBuf> = (0..n).map(|i| base.join(format!("part-{i}"))).collect();
        for (i, p) in parts.iter().enumerate() {
            run(&root, p, Partition::new(i as u64, n).unwrap());
        }
        if n > 1 {
            // Each partition holds only its scenes.
            let held: u64 = parts.iter().map(|p| ViewStoreReader::open(p).unwrap().len()).sum();
            assert_eq!(held, ViewStoreReader::open(&single).unwrap().len());
        }
        let out = base.join("merged");
        let mut rev = parts.clone();
        rev.reverse();
        let rep = merge_stores(&rev, &out, false).unwrap();
        assert_eq!(rep.partitions, n);
        assert_eq!(dir_bytes(&out), want, "N = {n}");
        // A rerun of the merge gives the same bytes again.
        merge_stores(&parts, &out, false).unwrap();
        assert_eq!(dir_bytes(&out), want, "N = {n}, rerun");
    }
}

#[test]
fn incomplete_or_mixed_partitions_are_refused() {
    let (_d, root, _single) = store_support::tmp();
    let base = root.parent().unwrap().to_path_buf();
    let p = |n: u64, i: u64| base.join(format!("p{n}-{i}"));
    for i in 0..3 {
        run(&root, &p(3, i), Partition::new(i, 3).unwrap());
    }
    run(&root, &p(2, 0), Partition::new(0, 2).unwrap());
    let err = |parts: &[PathBuf]| match merge_stores(parts, &base.join("o"), false) {
        Err(IngestError::Merge { detail, .. }) => detail,
        other => panic!("expected a merge error, got {other:?}"),
    };
    assert!(err(&[p(3, 0), p(3, 2)]).contains("missing: 1/3"));
    assert!(err(&[p(3, 0), p(3, 1), p(3, 1), p(3, 2)]).contains("given twice"));
    assert!(err(&[p(3, 0), p(3, 1), p(3, 2), p(2, 0)]).contains("among partitions of 3"));
    // An uncommitted partition (no manifest) is not a store.
    std::fs::remove_file(p(3, 1).join("manifest.json")).unwrap();
    let e = merge_stores(&[p(3, 0), p(3, 1), p(3, 2)], &base.join("o"), false).unwrap_err();
    assert!(e.to_string().contains("p3-1"), "{e}");
    // The output may not be an input.
    let e = merge_stores(&[p(2, 0)], &p(2, 0), false).unwrap_err();
    assert!(e.to_string().contains("one of the inputs"), "{e}");
}
