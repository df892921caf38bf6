//! `geloc demo` end to end at a tiny size: the outputs exist and agree with each other (layout
//! frames = store views + counted skips, pair tables, plan, training shards that verify, the
//! QA stage's checks and report with its parquet tables), and two runs with the same seed give
//! byte-identical training shards, summary, plan, checks and report (HTML and tables).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

use geloc_ingest::store::ViewStoreReader;
use geloc_shard::{verify_manifest, Manifest, ReadOptions, MANIFEST_NAME};
use serde_json::Value;

fn run_demo(out: &Path, seed: u64) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_geloc"))
        .args(["demo", "--scenes", "1", "--frames", "6", "--pairs-per-dataset", "8"])
        .args(["--batch", "4", "--seed", &seed.to_string(), "--out"])
        .arg(out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "geloc demo failed: {}\nstdout:\n{stdout}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn train_digests(out: &Path) -> Vec<(String, Vec<String>)> {
    let mut all = Vec::new();
    let mut dirs: Vec<_> =
        std::fs::read_dir(out.join("train")).unwrap().map(|e| e.unwrap().path()).collect();
    dirs.sort();
    for d in dirs {
        let m = Manifest::load(&d.join(MANIFEST_NAME)).unwrap();
        let name = d.file_name().unwrap().to_string_lossy().into_owned();
        all.push((name, m.shards.iter().map(|s| s.xxh3.clone()).collect()));
    }
    all
}

#[test]
fn demo_outputs_are_consistent_and_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let stdout = run_demo(&a, 3);
    let summary = json(&a.join("summary.json"));
    let datasets = summary["datasets"].as_object().unwrap();
    // Every dataset of the mixture is listed, available or not.
    assert_eq!(datasets.len(), 10, "{summary}");
    let mut ok = 0;
    for (ds, row) in datasets {
        assert!(stdout.contains(ds.as_str()), "summary table lacks {ds}:\n{stdout}");
        let status = row["status"].as_str().unwrap();
        let has_layout = geloc_layouts::get(ds).is_some();
        let has_adapter = geloc_ingest::Registry::builtin().get(ds).is_some();
        if !(has_layout && has_adapter) {
            assert!(status.starts_with("not available"), "{ds}: {status}");
            assert!(!a.join("store").join(ds).exists());
            continue;
        }
        assert_eq!(status, "ok", "{ds}");
        ok += 1;
        // Store views = frames the layout wrote - frames the ingest log counts as skipped.
        let store = ViewStoreReader::open(a.join("store").join(ds)).unwrap();
        let log = json(&a.join("store").join(ds).join("ingest_log.json"));
        let counts = &log["datasets"][ds.as_str()];
        let skipped = counts["skipped_frames"].as_u64().unwrap();
        let frames = row["layout_frames"].as_u64().unwrap();
        assert!(frames > 0, "{ds}: layout wrote no frames");
        assert_eq!(counts["scenes_skipped"].as_u64().unwrap(), 0, "{ds}: {log}");
        assert_eq!(store.len() + skipped, frames, "{ds}: views + skips != layout frames");
        assert_eq!(row["views_ingested"].as_u64().unwrap(), store.len(), "{ds}");
        assert_eq!(row["frames_skipped"].as_u64().unwrap(), skipped, "{ds}");
        // The pair table holds what the summary says, and names only stored views.
        let rows =
            geloc_pairs::table::read_table(&a.join("pairs").join(format!("{ds}.parquet"))).unwrap();
        assert_eq!(rows.len() as u64, row["pairs_mined"].as_u64().unwrap(), "{ds}");
        for r in &rows {
            for v in [&r.view_a, &r.view_b] {
                let key = geloc_ingest::store::view_key(ds, &r.scene, v);
                assert!(store.get(&key).unwrap().is_some(), "{ds}: pair names unknown view {key}");
            }
        }
        // Drawn pairs have their views in the training shards, which verify.
        let drawn = row["pairs_in_plan"].as_u64().unwrap();
        let records = row["shard_records"].as_u64().unwrap();
        if drawn > 0 {
            let manifest = a.join("train").join(ds).join(MANIFEST_NAME);
            assert!(verify_manifest(&manifest, ReadOptions::default()).unwrap().is_empty());
            let set = geloc_train::TrainSet::open(&manifest).unwrap();
            assert_eq!(set.len(), records, "{ds}");
            assert!(records >= 2 && records <= store.len(), "{ds}: {records} records");
        }
    }
    assert!(ok >= 1, "no dataset available: {summary}");
    // The plan draws pairs_per_dataset from every dataset that has pairs (whole batches).
    let plan = json(&a.join("plan").join("epoch-0.json"));
    let steps = plan["steps"].as_array().unwrap();
    let total: u64 = datasets.values().map(|r| r["pairs_in_plan"].as_u64().unwrap()).sum();
    assert_eq!(steps.len() as u64 * 4, total);
    for s in steps {
        assert_eq!(s["pairs"].as_array().unwrap().len(), 4);
    }

    // Stage 6: the checker's table and the QA report with its tables.
    assert!(stdout.contains("QA report: "), "{stdout}");
    let qa = a.join("qa");
    let checks = geloc_qa::table::read_checks(&qa.join("checks.parquet")).unwrap();
    let checked: u64 = datasets.values().filter_map(|r| r["pairs_checked"].as_u64()).sum();
    assert_eq!(checks.len() as u64, checked);
    assert_eq!(summary["qa"]["pairs_checked"].as_u64().unwrap(), checked);
    assert!(checked > 0);
    for (ds, row) in datasets {
        if let Some(n) = row["pairs_checked"].as_u64() {
            assert_eq!(n, checks.iter().filter(|c| &c.dataset == ds).count() as u64, "{ds}");
            let rate = row["check_pass_rate"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&rate), "{ds}: {rate}");
        }
    }
    let html = std::fs::read_to_string(qa.join("report.html")).unwrap();
    assert!(html.contains(&format!("{checked} pairs checked")));
    assert!(!html.contains("<script"));
    for t in [
        "datasets",
        "scenes",
        "skips",
        "table_overlap_bins",
        "table_buckets",
        "plan_buckets",
        "overlap_bins",
        "buckets",
        "flags",
        "error_hist",
        "auc",
        "worst",
        "checks",
    ] {
        assert!(qa.join(format!("{t}.parquet")).exists(), "missing {t}.parquet");
    }
    // The report's views per dataset are the stores' views.
    let dt = geloc_qa::tables::Table::read(&qa.join("datasets.parquet")).unwrap();
    let Some(geloc_qa::tables::Col::I64(views)) = dt.col("views") else { panic!("views") };
    let expected: Vec<i64> = datasets
        .values()
        .filter(|r| r["status"] == "ok")
        .map(|r| r["views_ingested"].as_i64().unwrap())
        .collect();
    assert_eq!(views, &expected);

    run_demo(&b, 3);
    let (da, db) = (train_digests(&a), train_digests(&b));
    assert!(!da.is_empty());
    assert_eq!(da, db, "same seed, different training shards");
    assert_eq!(
        std::fs::read(a.join("summary.json")).unwrap(),
        std::fs::read(b.join("summary.json")).unwrap()
    );
    assert_eq!(
        std::fs::read(a.join("plan").join("epoch-0.json")).unwrap(),
        std::fs::read(b.join("plan").join("epoch-0.json")).unwrap()
    );
    // The QA outputs are deterministic too (the HTML has no timestamps).
    let mut files: Vec<String> = std::fs::read_dir(a.join("qa"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert!(files.contains(&"report.html".to_owned()) && files.contains(&"summary.md".to_owned()));
    for f in &files {
        let (x, y) = (std::fs::read(a.join("qa").join(f)), std::fs::read(b.join("qa").join(f)));
        assert_eq!(x.unwrap(), y.unwrap(), "qa/{f} differs between two runs");
    }
}

#[test]
fn demo_refuses_a_non_empty_out() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("keep.txt"), b"x").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_geloc"))
        .args(["demo", "--out"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not empty"));
    assert!(tmp.path().join("keep.txt").exists());
}
