//! `geloc demo`: the whole pipeline on small synthetic data, in one command. For every dataset
//! with both a layout writer (geloc-layouts) and an ingest adapter (geloc-ingest): synthesize
//! it in its native layout, ingest it into a view store, mine its pairs into a pair table;
//! then plan one epoch of the geloc3r mixture scaled down to the available datasets, build
//! the training shards of the drawn pairs, check the drawn pairs on the shards and write the
//! QA report (`DIR/qa/report.html`), and print a summary table (also written as
//! `DIR/summary.json`). Datasets missing a writer or an adapter are listed as not available.
//! Progress goes to stderr; the same arguments give the same bytes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use geloc_layouts::LayoutSpec;
use geloc_pairs::plan::{Mixture, DATASETS};
use geloc_pairs::table::{catalog_from_rows, sort_rows, PairRow};
use geloc_shard::{verify_manifest, ReadOptions, MANIFEST_NAME};
use serde_json::json;

mod qa;
mod stages;

use stages::stage_dir;

/// The geloc3r mixture (manifests/geloc3r.toml), scaled down by `--pairs-per-dataset`.
const GELOC3R_TOML: &str = include_str!("../../manifests/geloc3r.toml");

const AFTER_HELP: &str = "\
Example:
  geloc demo --out out/demo

Writes DIR/raw/<dataset>/ (native layouts), DIR/store/<dataset>/ (view stores with
ingest_log.json), DIR/pairs/<dataset>.parquet (pair tables), DIR/plan/epoch-0.json (the
epoch's batches), DIR/train/<dataset>/ (training shards, manifest.json), DIR/qa/ (the
checker's checks.parquet and summary.md, the QA report report.html and its parquet tables)
and DIR/summary.json.
Images must be at least 512 pixels wide for the pairs to serve the 512-wide buckets.

QA findings (flags, exceeded gates) are reported, not fatal: `geloc check` is the gate.

Exit codes: 0 ok, 1 a shard set failed verification, 2 bad usage or bad input.";

/// Arguments of `geloc demo`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct DemoArgs {
    /// Output directory (must be empty or absent unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Seed of every synthetic scene (and of nothing else: the plan seed is the mixture's).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scenes per dataset.
    #[arg(long, default_value_t = 2)]
    scenes: usize,
    /// Frames per scene (writers may round to their rig).
    #[arg(long, default_value_t = 8)]
    frames: usize,
    /// Image width of the synthetic releases.
    #[arg(long, default_value_t = 512)]
    width: usize,
    /// Image height of the synthetic releases.
    #[arg(long, default_value_t = 384)]
    height: usize,
    /// Draws per dataset in the epoch (replaces the mixture's 50,000).
    #[arg(long, default_value_t = 64)]
    pairs_per_dataset: u64,
    /// Global batch of the plan.
    #[arg(long, default_value_t = 16)]
    batch: u64,
    /// Worker threads for ingest (0 = all cores); the output does not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Remove the demo's own subdirectories of a non-empty --out first.
    #[arg(long)]
    force: bool,
    /// Check at most N drawn pairs per dataset (a sample seeded with --seed; default all).
    #[arg(long)]
    qa_sample: Option<usize>,
}

/// One row of the summary.
#[derive(Debug, Clone, Default)]
struct Row {
    status: String,
    frames: u64,
    views: u64,
    skipped: u64,
    mined: u64,
    drawn: u64,
    records: u64,
    /// (pairs checked, pairs passing: no flag other than no_depth).
    check: Option<(u64, u64)>,
}

const SUBDIRS: [&str; 6] = ["raw", "store", "pairs", "plan", "train", "qa"];

fn prepare_out(out: &Path, force: bool) -> anyhow::Result<()> {
    if out.exists() {
        let non_empty = std::fs::read_dir(out)
            .with_context(|| format!("reading {}", out.display()))?
            .next()
            .is_some();
        if non_empty && !force {
            anyhow::bail!(
                "{} is not empty (pass --force to replace the demo's outputs)",
                out.display()
            );
        }
        for d in SUBDIRS {
            let p = out.join(d);
            if p.exists() {
                std::fs::remove_dir_all(&p).with_context(|| format!("removing {}", p.display()))?;
            }
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))
}

fn progress(t0: Instant, msg: &str) {
    eprintln!("[{:>6.1}s] {msg}", t0.elapsed().as_secs_f64());
}

/// Run `geloc demo`.
pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(a.scenes >= 1 && a.frames >= 2, "--scenes must be >= 1 and --frames >= 2");
    anyhow::ensure!(
        a.batch >= 1 && a.pairs_per_dataset >= 1,
        "--batch and --pairs-per-dataset must be >= 1"
    );
    prepare_out(&a.out, a.force)?;
    let t0 = Instant::now();
    let spec = LayoutSpec {
        scenes: a.scenes,
        frames: a.frames,
        width: Some(a.width),
        height: Some(a.height),
        seed: a.seed,
    };
    let registry = geloc_ingest::Registry::builtin();
    let mut rows: BTreeMap<&str, Row> = BTreeMap::new();
    let mut tables: Vec<PairRow> = Vec::new();
    for (ds, _) in DATASETS {
        let (layout, adapter) = (geloc_layouts::get(ds), registry.get(ds));
        let (Some(layout), Some(adapter)) = (layout, adapter) else {
            let missing = match (geloc_layouts::get(ds).is_some(), registry.get(ds).is_some()) {
                (false, false) => "no layout writer, no adapter",
                (false, true) => "no layout writer",
                _ => "no adapter",
            };
            rows.insert(ds, Row { status: format!("not available ({missing})"), ..Row::default() });
            continue;
        };
        let raw = stage_dir(&a.out, "raw", ds);
        let w = stages::synthesize(layout.as_ref(), &spec, &raw)?;
        progress(t0, &format!("{ds}: synthesized {} scenes, {} frames", w.scenes, w.frames));
        let store = stage_dir(&a.out, "store", ds);
        let ing = stages::ingest_dataset(adapter, &raw, &store, a.threads)?;
        progress(
            t0,
            &format!(
                "{ds}: ingested {} views ({} frames, {} scenes skipped)",
                ing.views, ing.skipped_frames, ing.skipped_scenes
            ),
        );
        let table = a.out.join("pairs").join(format!("{ds}.parquet"));
        let mined = stages::mine_dataset(ds, &store, &table)?;
        progress(t0, &format!("{ds}: mined {} pairs -> {}", mined.len(), table.display()));
        rows.insert(
            ds,
            Row {
                status: "ok".into(),
                frames: w.frames as u64,
                views: ing.views,
                skipped: ing.skipped_frames,
                mined: mined.len() as u64,
                ..Row::default()
            },
        );
        tables.extend(mined);
    }

    // Stage 4: plan one epoch over every table.
    sort_rows(&mut tables);
    let catalog = catalog_from_rows(&tables);
    let mut groups: BTreeMap<(String, String), Vec<PairRow>> = BTreeMap::new();
    for r in &tables {
        groups.entry((r.dataset.clone(), r.split.clone())).or_default().push(r.clone());
    }
    let mut mixture = Mixture::from_toml(GELOC3R_TOML, "manifests/geloc3r.toml")?;
    let mask = stages::plan_mask(&mixture);
    mixture.root = stages::scale_mixture(&mixture.root, a.pairs_per_dataset, &catalog, mask)
        .context("no dataset has usable pairs: nothing to plan")?;
    mixture.name = format!("{} (demo: {} pairs per dataset)", mixture.name, a.pairs_per_dataset);
    let planned = stages::plan_epoch(&mixture, &catalog, &groups, 0, a.batch)?;
    let plan_path = a.out.join("plan").join("epoch-0.json");
    write_json(&plan_path, &planned.json)?;
    progress(
        t0,
        &format!(
            "plan {:016x}: {} steps of {} pairs, {} distinct pairs -> {}",
            planned.hash,
            planned.steps,
            a.batch,
            planned.pairs.len(),
            plan_path.display()
        ),
    );

    // Stage 5: training shards of the drawn pairs.
    let mut failed = false;
    for (ds, row) in rows.iter_mut().filter(|(_, r)| r.status == "ok") {
        row.drawn = planned.draws.get(*ds).copied().unwrap_or(0);
        if row.drawn == 0 {
            continue;
        }
        let out = stage_dir(&a.out, "train", ds);
        let s = stages::build_dataset(ds, &stage_dir(&a.out, "store", ds), &planned.pairs, &out)?;
        row.records = s.manifest.record_count;
        let problems = verify_manifest(&out.join(MANIFEST_NAME), ReadOptions::default())
            .with_context(|| format!("{ds}: verifying {}", out.display()))?;
        for p in &problems {
            eprintln!("{ds}: shard problem: {}: {}", p.path.display(), p.error);
        }
        failed |= !problems.is_empty();
        progress(
            t0,
            &format!(
                "{ds}: built {} training records ({} verified problems) -> {}",
                row.records,
                problems.len(),
                out.display()
            ),
        );
    }
    // Stage 6: the checker on the built shards, and the QA report.
    let ingested: Vec<&str> =
        rows.iter().filter(|(_, r)| r.status == "ok").map(|(ds, _)| *ds).collect();
    let built: Vec<&str> =
        rows.iter().filter(|(_, r)| r.status == "ok" && r.records > 0).map(|(ds, _)| *ds).collect();
    let qa = qa::run_qa(
        &a.out,
        &ingested,
        &built,
        &tables,
        &planned.pairs,
        &plan_path,
        a.qa_sample,
        a.seed,
    )?;
    for (ds, c) in &qa.per_dataset {
        if let Some(r) = rows.get_mut(ds.as_str()) {
            r.check = Some(*c);
        }
    }
    let checked: u64 = qa.per_dataset.values().map(|c| c.0).sum();
    progress(
        t0,
        &format!(
            "QA: checked {checked} pairs ({}) -> {}",
            if qa.gates_passed { "all gates pass" } else { "QA GATES EXCEEDED" },
            qa.report.display()
        ),
    );
    // The demo reports QA findings; gating is `geloc check`'s job (exit 1 there).
    if !qa.gates_passed {
        eprintln!("QA gates exceeded: see {}", a.out.join("qa").join("summary.md").display());
    }

    let summary = summary_json(&a, &rows, planned.hash, &qa);
    let summary_path = a.out.join("summary.json");
    write_json(&summary_path, &summary)?;
    print_table(&rows);
    for (ds, r) in &rows {
        if r.status == "ok" && r.mined > 0 && r.drawn == 0 {
            println!("note: {ds}: no mined pair serves a plan bucket (stored images smaller than the 512-wide buckets), so the plan draws none");
        }
    }
    println!("summary: {}", summary_path.display());
    println!("plan:    {}", plan_path.display());
    print!("\n{}", qa.summary);
    println!("QA report: {}", qa.report.display());
    Ok(if failed { ExitCode::from(super::EXIT_CHECK_FAILED) } else { ExitCode::SUCCESS })
}

fn write_json(path: &Path, v: &serde_json::Value) -> anyhow::Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let mut bytes = serde_json::to_vec_pretty(v)?;
    bytes.push(b'\n');
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

fn summary_json(
    a: &DemoArgs,
    rows: &BTreeMap<&str, Row>,
    plan_hash: u64,
    qa: &qa::QaOutcome,
) -> serde_json::Value {
    let datasets: serde_json::Map<String, serde_json::Value> = rows
        .iter()
        .map(|(ds, r)| {
            let v = json!({
                "status": r.status, "layout_frames": r.frames, "views_ingested": r.views,
                "frames_skipped": r.skipped, "pairs_mined": r.mined, "pairs_in_plan": r.drawn,
                "shard_records": r.records,
                "pairs_checked": r.check.map(|c| c.0),
                "check_pass_rate": r.check.filter(|c| c.0 > 0).map(|c| c.1 as f64 / c.0 as f64),
            });
            ((*ds).to_owned(), v)
        })
        .collect();
    json!({
        "format": "geloc-demo-summary", "version": 1,
        "args": {"seed": a.seed, "scenes": a.scenes, "frames": a.frames, "width": a.width,
                 "height": a.height, "pairs_per_dataset": a.pairs_per_dataset, "batch": a.batch},
        "plan_hash": format!("{plan_hash:016x}"),
        "qa": {"report": "qa/report.html", "checks": "qa/checks.parquet",
               "pairs_checked": qa.per_dataset.values().map(|c| c.0).sum::<u64>(),
               "gates_passed": qa.gates_passed, "qa_sample": a.qa_sample},
        "datasets": datasets,
    })
}

fn print_table(rows: &BTreeMap<&str, Row>) {
    println!(
        "{:<15} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>9}  status",
        "dataset", "frames", "views", "skipped", "mined", "in plan", "records", "check"
    );
    for (ds, r) in rows {
        if r.status == "ok" {
            let check = r.check.map_or("-".to_owned(), |c| format!("{}/{}", c.1, c.0));
            println!(
                "{:<15} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>9}  ok",
                ds, r.frames, r.views, r.skipped, r.mined, r.drawn, r.records, check
            );
        } else {
            println!(
                "{:<15} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>9}  {}",
                ds, "-", "-", "-", "-", "-", "-", "-", r.status
            );
        }
    }
}
