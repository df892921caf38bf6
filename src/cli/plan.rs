//! `geloc plan show`: print the epoch plan of a mixture for one rank (human or JSON).
//!
//! Pairs come from pair tables (`--tables DIR`: every `*.parquet` in DIR, crates/pairs
//! `table` schema) or, without tables, from synthetic counts: every source gets
//! `--synthetic-pairs` pairs that serve all five buckets (the output says so).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand};
use geloc_pairs::plan::{Catalog, EpochPlan, Mixture, SourcePairs};
use geloc_pairs::table::{catalog_from_rows, read_table, sort_rows, PairRow};
use serde_json::json;

use super::EXIT_BAD_INPUT;

const AFTER_HELP: &str = "\
Example:
  geloc plan show --mixture manifests/geloc3r.toml --epoch 0 --rank 0 --world 8 --batch 256

--batch is the global batch (pairs per step over all ranks); --world must divide it. Every rank
has the same number of steps; rank r's slice of step s is positions
[s*B + r*B/W, s*B + (r+1)*B/W) of the epoch order. Resume state = (plan hash, epoch, step).

No --partition: a plan is a pure function of (mixture, seed, epoch) and the pairs of all
tables together (draws mix datasets and scenes), writes no per-scene output and takes
milliseconds; run it once on the merged pair tables (docs/SCALE.md).

Exit codes: 0 ok, 2 bad usage or bad input.";

/// Arguments of `geloc plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    #[command(subcommand)]
    command: PlanCommand,
}

#[derive(Debug, Subcommand)]
enum PlanCommand {
    /// Show the plan of one epoch for one rank.
    #[command(after_help = AFTER_HELP)]
    Show(ShowArgs),
}

#[derive(Debug, Args)]
struct ShowArgs {
    /// Mixture spec (TOML; see manifests/geloc3r.toml).
    #[arg(long)]
    mixture: PathBuf,
    /// Epoch.
    #[arg(long, default_value_t = 0)]
    epoch: u64,
    /// Rank.
    #[arg(long, default_value_t = 0)]
    rank: u64,
    /// Number of ranks (must divide --batch).
    #[arg(long, default_value_t = 1)]
    world: u64,
    /// Global batch (pairs per step over all ranks).
    #[arg(long)]
    batch: u64,
    /// Directory of pair tables (*.parquet); without it, synthetic counts are used.
    #[arg(long)]
    tables: Option<PathBuf>,
    /// Pairs per source when no tables are given.
    #[arg(long, default_value_t = 100_000)]
    synthetic_pairs: usize,
    /// Steps to list (from --from-step).
    #[arg(long, default_value_t = 2)]
    steps: u64,
    /// First step to list (e.g. a resume step).
    #[arg(long, default_value_t = 0)]
    from_step: u64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Run `geloc plan`.
pub fn run(args: PlanArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        PlanCommand::Show(a) => show(a),
    }
}

fn load_tables(dir: &Path) -> anyhow::Result<Vec<PairRow>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
        .collect();
    files.sort();
    anyhow::ensure!(!files.is_empty(), "no *.parquet pair tables in {}", dir.display());
    let mut rows = Vec::new();
    for f in files {
        rows.extend(read_table(&f)?);
    }
    sort_rows(&mut rows);
    Ok(rows)
}

fn show(a: ShowArgs) -> anyhow::Result<ExitCode> {
    let text = match std::fs::read_to_string(&a.mixture) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {}: {e}", a.mixture.display());
            return Ok(ExitCode::from(EXIT_BAD_INPUT));
        }
    };
    let mixture = match Mixture::from_toml(&text, &a.mixture.display().to_string()) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(EXIT_BAD_INPUT));
        }
    };
    let (catalog, groups, source_note) = match &a.tables {
        Some(dir) => {
            let rows = load_tables(dir)?;
            let mut groups: BTreeMap<(String, String), Vec<PairRow>> = BTreeMap::new();
            for r in &rows {
                groups.entry((r.dataset.clone(), r.split.clone())).or_default().push(r.clone());
            }
            // Split "all" = every split of the dataset in split order (as the plan's lookup).
            let mut datasets: Vec<String> = groups.keys().map(|(d, _)| d.clone()).collect();
            datasets.dedup();
            for d in datasets {
                let all: Vec<PairRow> = groups
                    .iter()
                    .filter(|((x, s), _)| *x == d && s != "all")
                    .flat_map(|(_, v)| v.iter().cloned())
                    .collect();
                groups.entry((d, "all".to_string())).or_insert(all);
            }
            (catalog_from_rows(&rows), Some(groups), format!("pair tables in {}", dir.display()))
        }
        None => {
            let mut c = Catalog::new();
            for s in mixture.root.sources() {
                c.insert(
                    (s.dataset.clone(), s.split.clone()),
                    SourcePairs::synthetic(a.synthetic_pairs),
                );
            }
            let note = format!(
                "SYNTHETIC counts: {} pairs per source, all serving every bucket (no --tables)",
                a.synthetic_pairs
            );
            (c, None, note)
        }
    };
    let plan = match EpochPlan::new(&mixture, &catalog, a.epoch, a.batch) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(EXIT_BAD_INPUT));
        }
    };
    let sources = plan.sources();
    let mut batches = Vec::new();
    for step in a.from_step..(a.from_step + a.steps).min(plan.steps()) {
        let b = match plan.rank_batch(step, a.rank, a.world) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(ExitCode::from(EXIT_BAD_INPUT));
            }
        };
        let items: Vec<serde_json::Value> = b
            .items
            .iter()
            .map(|it| {
                let (d, sp) = sources[it.source];
                let row = groups.as_ref().and_then(|g| g.get(&(d.to_string(), sp.to_string())))
                    .and_then(|rows| rows.get(it.pair as usize));
                json!({
                    "position": it.position, "dataset": d, "split": sp, "pair": it.pair,
                    "scene": row.map(|r| r.scene.clone()),
                    "view_a": row.map(|r| r.view_a.clone()), "view_b": row.map(|r| r.view_b.clone()),
                })
            })
            .collect();
        batches.push(json!({"step": b.step, "bucket": b.bucket.to_string(),
            "substituted": b.substituted, "resume": plan.resume_state(b.step + 1), "items": items}));
    }
    let summary = plan.summary();
    let out = json!({
        "mixture": mixture.name, "pairs_from": source_note, "plan_hash": format!("{:016x}", plan.hash()),
        "epoch": plan.epoch(), "global_batch": plan.global_batch(), "world": a.world, "rank": a.rank,
        "per_rank_batch": plan.global_batch() / a.world.max(1), "steps": plan.steps(),
        "total_draws": plan.total_draws(), "dropped": plan.total_draws() - plan.steps() * plan.global_batch(),
        "buckets": mixture.buckets.iter().map(|b| b.to_string()).collect::<Vec<_>>(),
        "sources": summary, "batches": batches,
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!("mixture {:?}, plan {:016x}, epoch {}", mixture.name, plan.hash(), plan.epoch());
    println!("pairs from: {}", out["pairs_from"].as_str().unwrap_or(""));
    println!(
        "global batch {}, world {}, rank {} ({} pairs per step), {} steps per rank, {} draws ({} dropped)",
        plan.global_batch(), a.world, a.rank, out["per_rank_batch"], plan.steps(), plan.total_draws(), out["dropped"]
    );
    println!(
        "{:<16} {:<6} {:>12} {:>12} {:>10} {:>8}",
        "dataset", "split", "table rows", "usable", "draws", "tiles"
    );
    for s in &summary {
        let tiles = if s.usable == 0 { 0.0 } else { s.draws as f64 / s.usable as f64 };
        println!(
            "{:<16} {:<6} {:>12} {:>12} {:>10} {:>8.3}",
            s.dataset, s.split, s.table_rows, s.usable, s.draws, tiles
        );
    }
    for b in &batches {
        println!(
            "step {} bucket {} (substituted {}), resume after: {}",
            b["step"],
            b["bucket"].as_str().unwrap_or(""),
            b["substituted"],
            b["resume"]
        );
        for it in b["items"].as_array().into_iter().flatten().take(8) {
            let views = match (it["view_a"].as_str(), it["view_b"].as_str()) {
                (Some(x), Some(y)) => {
                    format!(" {} / {} -- {}", it["scene"].as_str().unwrap_or(""), x, y)
                }
                _ => String::new(),
            };
            println!(
                "  pos {:>9} {:<14} pair {:>8}{views}",
                it["position"],
                it["dataset"].as_str().unwrap_or(""),
                it["pair"]
            );
        }
        let n = b["items"].as_array().map_or(0, Vec::len);
        if n > 8 {
            println!("  ... {} more", n - 8);
        }
    }
    Ok(ExitCode::SUCCESS)
}
