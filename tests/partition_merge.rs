#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `--partition i/N` on every stage and `geloc merge`: for N = 1, 2, 3 and 7, ingest (3
//! datasets, 10 scenes) -> pairs mine -> build -> check run once per partition, merged stage
//! by stage, give exactly the files of a single unpartitioned run (sorted listing and every
//! file's bytes: view-store shards, manifests, store.json, ingest logs and journals, pair
//! tables, training shards, checks.parquet, summary.md). With 7 partitions some partitions
//! hold no scene of a dataset, so empty partition outputs are merged too. Incomplete sets of
//! partitions are refused.

mod scale_support;

use scale_support::{assert_same, geloc, listing, merge, pipeline, run, write_raw, RunOpts};

#[test]
fn merged_partitions_are_byte_identical_to_a_single_run() {
    let t = tempfile::tempdir().unwrap();
    let raw = write_raw(t.path());
    let single = t.path().join("single");
    let opts = |p: String| RunOpts { partition: p, threads: None };
    let code = pipeline(&raw, &single, &opts("0/1".into()));
    let want = listing(&single);
    let shards = |prefix: &str| want.keys().filter(|k| k.contains(prefix)).count();
    assert!(shards("stores/blendedmvs/views-") >= 2, "store rollover is exercised");
    assert!(shards("train/train-") >= 2, "training-shard rollover is exercised");
    assert!(want.keys().any(|k| k == "qa/checks.parquet"));
    for n in [1usize, 2, 3, 7] {
        let base = t.path().join(format!("n{n}"));
        let parts: Vec<_> = (0..n).map(|i| base.join(format!("part-{i}"))).collect();
        for (i, p) in parts.iter().enumerate() {
            pipeline(&raw, p, &opts(format!("{i}/{n}")));
        }
        if n > 1 {
            assert!(parts[0].join("train/partition.json").exists(), "partition marker");
        }
        let merged = base.join("merged");
        let mut order = parts.clone();
        order.rotate_left(n / 2); // any order of the inputs
        assert_eq!(merge(&order, &merged), code, "N = {n}: merged check exit code");
        assert_same(&listing(&merged), &want, &format!("N = {n}"));
    }
    // A missing partition is refused (exit 2, naming it).
    let base = t.path().join("n3");
    let out = geloc()
        .args(["merge", "pairs", "--out"])
        .arg(t.path().join("bad"))
        .arg(base.join("part-0/pairs"))
        .arg(base.join("part-2/pairs"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing: 1/3"));
    let mut c = geloc();
    c.args(["merge", "build", "--out"]).arg(t.path().join("bad2"));
    c.arg(base.join("part-0/train")).arg(base.join("part-0/train"));
    assert_eq!(run(&mut c, &[2]), 2, "a duplicate partition is refused");
}
