#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `geloc check` and `geloc report` through the binary: on shards built by the pipeline
//! (synth --layout -> ingest -> pairs mine -> build -> check -> report), with a pair table
//! whose views are swapped and a row naming a missing view (table_mismatch, exit 1), and the
//! exit codes of the gates (1) and of bad input (2).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use geloc_pairs::table::{read_table, write_table};
use geloc_qa::stats::overlap_bin;
use geloc_qa::table::read_checks;
use geloc_qa::tables::{Col, Table};
use geloc_qa::Flag;

const DS: &str = "scannetpp";

fn geloc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_geloc")).args(args).output().unwrap()
}

fn ok(o: &Output, what: &str) -> String {
    assert!(
        o.status.success(),
        "{what} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// synth --layout -> ingest -> pairs mine -> build; returns (store, table, manifest).
fn pipeline(root: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let (raw, store, pairs, train) =
        (root.join("raw"), root.join("store"), root.join("pairs"), root.join("train"));
    ok(
        &geloc(&[
            "synth",
            "--layout",
            DS,
            "--scenes",
            "2",
            "--frames",
            "6",
            "--width",
            "512",
            "--height",
            "384",
            "--seed",
            "5",
            "--out",
            s(&raw),
        ]),
        "synth",
    );
    ok(&geloc(&["ingest", "--dataset", DS, "--root", s(&raw), "--out", s(&store)]), "ingest");
    ok(&geloc(&["pairs", "mine", "--store", s(&store), "--out", s(&pairs)]), "pairs mine");
    let table = pairs.join(format!("{DS}.parquet"));
    assert!(!read_table(&table).unwrap().is_empty(), "no pair mined");
    ok(&geloc(&["build", "--store", s(&store), "--pairs", s(&table), "--out", s(&train)]), "build");
    (store, table, train.join("manifest.json"))
}

fn i64s(t: &Table, c: &str) -> Vec<i64> {
    match t.col(c) {
        Some(Col::I64(v)) => v.clone(),
        other => panic!("{}: column {c}: {other:?}", t.name),
    }
}

#[test]
fn check_and_report_on_built_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let (store, table, manifest) = pipeline(tmp.path());
    let rows = read_table(&table).unwrap();

    // Clean data: every row checked, no flag, exit 0.
    let qa = tmp.path().join("qa");
    let out = ok(
        &geloc(&["check", "--shards", s(&manifest), "--pairs", s(&table), "--out", s(&qa)]),
        "check",
    );
    assert!(out.contains(&format!("{} pairs checked", rows.len())), "{out}");
    let checks = read_checks(&qa.join("checks.parquet")).unwrap();
    assert_eq!(checks.len(), rows.len());
    let mut compared = std::collections::BTreeSet::new();
    for c in &checks {
        assert_eq!(c.flags, 0, "clean pair flagged: {c:?}");
        // Compared with the table unless a delivered view is cropped (then NaN).
        if c.table_overlap_ab.is_finite() {
            assert!((c.table_overlap_ab - c.corr_overlap_ab).abs() <= 0.1, "{c:?}");
            assert!((c.table_overlap_ba - c.corr_overlap_ba).abs() <= 0.1, "{c:?}");
            compared.insert((c.view_a.clone(), c.view_b.clone()));
        }
    }
    eprintln!("{} of {} rows compared with the table", compared.len(), checks.len());
    assert!(!compared.is_empty(), "no row compared: the swap test would test nothing");

    // Swapped views (overlaps kept) and a row naming a view that is not in the shards.
    let key = |r: &geloc_pairs::table::PairRow, v: &str| {
        geloc_train::pair_table::row_key(&r.dataset, &r.scene, v)
    };
    let mut bad = rows.clone();
    let mut n_asym = 0;
    for r in bad.iter_mut() {
        let asym = (r.overlap_ab - r.overlap_ba).abs() > 0.1 + 0.05;
        n_asym += usize::from(asym && compared.contains(&(key(r, &r.view_a), key(r, &r.view_b))));
        std::mem::swap(&mut r.view_a, &mut r.view_b);
    }
    let mut ghost = rows[0].clone();
    ghost.view_b = "no-such-frame".into();
    bad.push(ghost);
    let bad_table = tmp.path().join("swapped.parquet");
    write_table(&bad_table, &mut bad.clone()).unwrap();
    let qa2 = tmp.path().join("qa-swapped");
    let o = geloc(&["check", "--shards", s(&manifest), "--pairs", s(&bad_table), "--out", s(&qa2)]);
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(o.status.code(), Some(1), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("GATE EXCEEDED: table_mismatch"), "{stdout}");
    assert!(stdout.contains("not in the shards"), "{stdout}");
    let swapped = read_checks(&qa2.join("checks.parquet")).unwrap();
    assert_eq!(swapped.len(), rows.len() + 1);
    assert!(n_asym > 0, "no asymmetric compared pair: the swap would not be visible");
    let flagged = swapped.iter().filter(|c| c.has(Flag::TableMismatch)).count();
    eprintln!("swapped table: {flagged} flagged; {n_asym} asymmetric compared rows + 1 missing");
    assert!(flagged > n_asym, "{flagged} flagged, {n_asym} asymmetric + 1 missing");
    for c in &swapped {
        // Only table_mismatch is added by the swap: the geometry of the pair is the same.
        assert_eq!(c.flags & !Flag::TableMismatch.bit(), 0, "{c:?}");
    }
    let missing = swapped.iter().find(|c| c.view_b.ends_with("no-such-frame")).unwrap();
    assert_eq!(missing.flags, Flag::TableMismatch.bit());
    assert!(missing.depth_consistency.is_nan());

    // The report: views from the store and its ingest log, pairs from the table.
    let rep = tmp.path().join("report");
    let md = ok(
        &geloc(&[
            "report",
            "--store",
            s(&store),
            "--pairs",
            s(&table),
            "--shards",
            s(&manifest),
            "--check",
            s(&qa.join("checks.parquet")),
            "--out",
            s(&rep),
        ]),
        "report",
    );
    assert!(md.contains("| flag | pairs | fraction |"), "{md}");
    let html = std::fs::read_to_string(rep.join("report.html")).unwrap();
    let log: serde_json::Value =
        serde_json::from_slice(&std::fs::read(store.join("ingest_log.json")).unwrap()).unwrap();
    let datasets = Table::read(&rep.join("datasets.parquet")).unwrap();
    assert_eq!(i64s(&datasets, "views"), vec![log["datasets"][DS]["views"].as_i64().unwrap()]);
    assert_eq!(
        i64s(&datasets, "frames_skipped"),
        vec![log["datasets"][DS]["skipped_frames"].as_i64().unwrap()]
    );
    let scenes = Table::read(&rep.join("scenes.parquet")).unwrap();
    assert_eq!(i64s(&scenes, "views").len(), log["scenes"].as_object().unwrap().len());
    let Some(Col::F64(valid)) = scenes.col("depth_valid_frac") else { panic!("valid depth") };
    assert!(valid.iter().all(|v| *v > 0.0 && *v <= 1.0), "{valid:?}");
    // Pairs per overlap bin of the table = the rows binned here.
    let bins = Table::read(&rep.join("table_overlap_bins.parquet")).unwrap();
    let counts = i64s(&bins, "pairs");
    let mut expected = vec![0i64; counts.len()];
    for r in &rows {
        expected[overlap_bin(r.overlap_ab.min(r.overlap_ba)).unwrap_or(counts.len() - 1)] += 1;
    }
    assert_eq!(counts, expected);
    let total: i64 = counts.iter().sum();
    assert!(html.contains(&format!("<th class=l>total</th><th>{}</th>", counts[0])), "totals");
    assert_eq!(total, rows.len() as i64);
    // Gallery from the shards.
    assert!(html.contains("data:image/jpeg;base64,"));
}

#[test]
fn check_exit_codes_follow_the_gates() {
    let tmp = tempfile::tempdir().unwrap();
    let synth = ["--synth", "orbit", "--frames", "6", "--width", "192", "--height", "144"];
    let run = |extra: &[&str], out: &str| {
        let dir = tmp.path().join(out);
        let mut a = vec!["check"];
        a.extend_from_slice(&synth);
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--out", s(&dir)]);
        geloc(&a)
    };
    let clean = run(&[], "clean");
    assert_eq!(clean.status.code(), Some(0), "{}", String::from_utf8_lossy(&clean.stdout));
    // A fault: inconsistent depth on every pair exceeds its 1 % gate.
    let w2c = run(&["--fault", "w2c"], "w2c");
    let stdout = String::from_utf8_lossy(&w2c.stdout);
    assert_eq!(w2c.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("GATE EXCEEDED: inconsistent_depth"), "{stdout}");
    let md = std::fs::read_to_string(tmp.path().join("w2c").join("summary.md")).unwrap();
    assert_eq!(md, stdout);
    // Thresholds from a TOML file: the same clean data fails a stricter overlap threshold.
    let cfg = tmp.path().join("strict.toml");
    std::fs::write(&cfg, "[thresholds]\nmin_overlap = 0.99\n").unwrap();
    let strict = run(&["--config", s(&cfg)], "strict");
    let stdout = String::from_utf8_lossy(&strict.stdout);
    assert_eq!(strict.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("GATE EXCEEDED: low_overlap"), "{stdout}");
    // ... and passes again when the gate allows it.
    std::fs::write(&cfg, "[thresholds]\nmin_overlap = 0.99\n[gates]\nlow_overlap = 1.0\n").unwrap();
    assert_eq!(run(&["--config", s(&cfg)], "lenient").status.code(), Some(0));
    // Bad input: an unknown key, a missing shard set.
    std::fs::write(&cfg, "[thresholds]\nmin_overlapp = 0.5\n").unwrap();
    let bad = run(&["--config", s(&cfg)], "bad");
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("min_overlapp"));
    let o = geloc(&["check", "--shards", "/nonexistent/manifest.json", "--out", s(tmp.path())]);
    assert_eq!(o.status.code(), Some(2));
}
