#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `geloc merge build` without `--shard-bytes`: a partitioned build records its shard size in
//! `partition.json`, so the merge of N = 2 partitions built with a non-default
//! `--shard-bytes` is byte-identical to the single build (several shards, so the size
//! matters); a different `--shard-bytes` is refused, and so is a merge of outputs that record
//! none without the flag.

mod scale_support;

use scale_support::{
    assert_same, geloc, listing, pipeline, run, write_raw, RunOpts, TRAIN_SHARD_BYTES,
};

#[test]
fn merge_build_reads_the_shard_size_from_the_partitions() {
    let t = tempfile::tempdir().unwrap();
    let raw = write_raw(t.path());
    let opts = |p: &str| RunOpts { partition: p.into(), threads: None };
    let single = t.path().join("single");
    pipeline(&raw, &single, &opts("0/1"));
    let want = listing(&single.join("train"));
    assert!(want.keys().filter(|k| k.starts_with("train-")).count() >= 2, "several shards");
    let parts: Vec<_> = (0..2).map(|i| t.path().join(format!("part-{i}"))).collect();
    for (i, p) in parts.iter().enumerate() {
        pipeline(&raw, p, &opts(&format!("{i}/2")));
    }
    let marker = std::fs::read_to_string(parts[0].join("train/partition.json")).unwrap();
    assert!(marker.contains(&format!("\"shard_bytes\": {TRAIN_SHARD_BYTES}")), "{marker}");

    let merged = t.path().join("merged");
    let mut c = geloc();
    c.args(["merge", "build", "--out"]).arg(&merged);
    c.args(parts.iter().map(|p| p.join("train")));
    assert_eq!(run(&mut c, &[0]), 0);
    assert_same(&listing(&merged), &want, "merge without --shard-bytes");

    let mut c = geloc();
    c.args(["merge", "build", "--shard-bytes", "12345", "--out"]).arg(t.path().join("bad"));
    c.args(parts.iter().map(|p| p.join("train")));
    let out = c.output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--shard-bytes 12345 differs"), "{err}");

    // A single build records nothing: the flag is needed.
    let mut c = geloc();
    c.args(["merge", "build", "--out"]).arg(t.path().join("bad2")).arg(single.join("train"));
    let out = c.output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("pass the --shard-bytes"), "{err}");
}
