#![allow(clippy::unwrap_used, clippy::expect_used)]
//! [`merge_sets`]: partition builds merged are byte-identical to the single build (files and
//! manifest, with shard rollover); overlapping or misassigned inputs are refused.

mod common;

use std::path::{Path, PathBuf};

use geloc_core::Partition;
use geloc_train::merge::merge_sets;
use geloc_train::{build, TrainError};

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
fn merged_partition_builds_equal_the_single_build() {
    let f = common::fixture();
    let want = files(&f.dir);
    assert!(want.len() > 2, "the fixture must roll over to several shards");
    let tmp = tempfile::tempdir().unwrap();
    for n in [1u64, 2, 3] {
        let mut parts: Vec<(PathBuf, Partition)> = Vec::new();
        for i in 0..n {
            let mut o = common::opts();
            o.partition = (i, n);
            let dir = tmp.path().join(format!("n{n}-p{i}"));
            build(&f.source, &f.pairs, &dir, &o).unwrap();
            parts.push((dir, Partition::new(i, n).unwrap()));
        }
        parts.reverse();
        let out = tmp.path().join(format!("merged-{n}"));
        merge_sets(&parts, &out, common::opts().set).unwrap();
        assert_eq!(files(&out), want, "N = {n}");
    }
    // The same input twice: a scene in two inputs.
    let p = (f.dir.clone(), Partition::ALL);
    let e = merge_sets(&[p.clone(), p], &tmp.path().join("dup"), common::opts().set).unwrap_err();
    assert!(matches!(&e, TrainError::Merge { detail, .. } if detail.contains("also in")), "{e}");
    // A set claimed to be a partition it is not.
    let wrong = (f.dir.clone(), Partition::new(1, 2).unwrap());
    let e = merge_sets(&[wrong], &tmp.path().join("wrong"), common::opts().set).unwrap_err();
    assert!(e.to_string().contains("not in partition 1/2"), "{e}");
}
