#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Determinism across thread counts: the pipeline (ingest -> pairs mine -> build -> check,
//! 3 datasets, 10 scenes) run with 1, 2 and 8 threads (`RAYON_NUM_THREADS` for every stage
//! and `geloc ingest --threads`) writes byte-identical files, and so does a 2-partition run
//! with 8 threads once merged.

mod scale_support;

use scale_support::{assert_same, listing, merge, pipeline, write_raw, RunOpts};

#[test]
fn outputs_do_not_depend_on_the_thread_count() {
    let t = tempfile::tempdir().unwrap();
    let raw = write_raw(t.path());
    let run = |threads: usize, partition: &str, dir: &str| {
        let out = t.path().join(dir);
        let o = RunOpts { partition: partition.into(), threads: Some(threads) };
        (pipeline(&raw, &out, &o), out)
    };
    let (code1, one) = run(1, "0/1", "t1");
    let want = listing(&one);
    assert!(want.len() > 10, "the pipeline wrote its outputs");
    for threads in [2, 8] {
        let (code, dir) = run(threads, "0/1", &format!("t{threads}"));
        assert_eq!(code, code1);
        assert_same(&listing(&dir), &want, &format!("{threads} threads"));
    }
    let parts: Vec<_> = (0..2).map(|i| run(8, &format!("{i}/2"), &format!("p{i}")).1).collect();
    let merged = t.path().join("merged");
    assert_eq!(merge(&parts, &merged), code1);
    assert_same(&listing(&merged), &want, "2 partitions x 8 threads, merged");
}
