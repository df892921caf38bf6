//! `geloc report`: the offline HTML QA report (inline SVG plots, embedded images) and its
//! parquet tables, from a `geloc check` table plus the view stores and their ingest logs,
//! the pair tables, the epoch plan and the training shards (or the same synthetic scene);
//! prints the markdown summary.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use geloc_qa::report::{
    gallery_lines, scene_stats, worst_pairs, write_report, GalleryItem, ReportInput,
};
use geloc_qa::shards::{is_parquet, load_pair};
use geloc_qa::stats::{plan_counts, shard_scene_stats, store_scene_stats, table_counts, SceneStat};
use geloc_qa::table::read_checks;
use geloc_qa::PairCheck;
use geloc_train::TrainSet;

use super::check::SynthOpts;

const AFTER_HELP: &str = "\
Examples:
  geloc report --store stores/co3d --pairs pairs/co3d.parquet --plan plan/epoch-0.json \\
      --shards train/co3d/manifest.json --check qa/checks.parquet --out report/
  geloc report --synth orbit --frames 12 --check qa/checks.parquet --out report/

Views per dataset and scene (ingested, skipped with the ingest log's reasons, depth validity
and range, metric) come from --store (view stores and their ingest_log.json), else from the
--shards views. --pairs (parquet pair tables) gives pairs per overlap bin and per bucket,
--plan (an epoch plan JSON as written by geloc demo) draws per bucket; the worst-pairs
gallery takes its images from --shards (or --synth).

Output: DIR/report.html (one self-contained file: no scripts, no network, no timestamps)
and one parquet table per plot or table beside it (datasets, scenes, skips,
table_overlap_bins, table_buckets, plan_buckets, overlap_bins, buckets, flags, error_hist,
auc, worst, checks).

Exit codes: 0 ok, 2 bad usage or bad input.";

/// Arguments of `geloc report`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct ReportArgs {
    /// View store directory (repeatable): views and skips per scene, from its ingest log.
    #[arg(long)]
    store: Vec<PathBuf>,
    /// Pair table (parquet, geloc_pairs_v1; repeatable): pairs per overlap bin and bucket.
    #[arg(long)]
    pairs: Vec<PathBuf>,
    /// Epoch plan (JSON, `geloc demo`'s plan/epoch-N.json): draws per bucket.
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Training-shard set manifest (repeatable): gallery images.
    #[arg(long)]
    shards: Vec<PathBuf>,
    /// The `geloc check` table (checks.parquet).
    #[arg(long)]
    check: PathBuf,
    /// Pairs in the worst-pairs gallery.
    #[arg(long, default_value_t = 6)]
    worst: usize,
    /// Report title.
    #[arg(long, default_value = "geloc data QA report")]
    title: String,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    synth: SynthOpts,
}

/// What a report is built from (the CLI's arguments; `geloc demo` fills it too).
#[derive(Debug, Clone, Default)]
pub struct Sources {
    /// View stores.
    pub stores: Vec<PathBuf>,
    /// Pair tables.
    pub pairs: Vec<PathBuf>,
    /// Epoch plan JSON.
    pub plan: Option<PathBuf>,
    /// Training-shard manifests.
    pub shards: Vec<PathBuf>,
    /// Worst pairs shown.
    pub worst: usize,
    /// Title.
    pub title: String,
}

fn gallery_from_shards(
    sets: &[TrainSet],
    checks: &[PairCheck],
    worst: usize,
) -> anyhow::Result<Vec<GalleryItem>> {
    let mut out = Vec::new();
    for i in worst_pairs(checks, worst) {
        let c = &checks[i];
        let short = usize::try_from(c.bucket)?;
        for set in sets {
            if let Some([(va, ra), (vb, rb)]) = load_pair(set, &c.view_a, &c.view_b, short)? {
                out.push(GalleryItem {
                    check: c.clone(),
                    lines: gallery_lines(&va, &vb, 40),
                    image_a: (va.width, va.height, ra),
                    image_b: (vb.width, vb.height, rb),
                });
                break;
            }
        }
    }
    Ok(out)
}

/// Build the report of `checks` from `src` into `out`; returns the markdown summary.
pub fn build(out: &Path, checks: Vec<PairCheck>, src: &Sources) -> anyhow::Result<String> {
    let sets: Vec<TrainSet> = src
        .shards
        .iter()
        .map(|p| TrainSet::open(p).with_context(|| format!("opening {}", p.display())))
        .collect::<anyhow::Result<_>>()?;
    let mut scenes: Vec<SceneStat> = Vec::new();
    if src.stores.is_empty() {
        for set in &sets {
            scenes.extend(shard_scene_stats(set)?);
        }
    } else {
        for s in &src.stores {
            scenes.extend(store_scene_stats(s)?);
        }
    }
    scenes.sort_by(|a, b| (&a.dataset, &a.scene).cmp(&(&b.dataset, &b.scene)));
    let mut rows = Vec::new();
    for p in &src.pairs {
        anyhow::ensure!(is_parquet(p)?, "{}: not a parquet pair table", p.display());
        rows.extend(
            geloc_pairs::table::read_table(p)
                .with_context(|| format!("reading {}", p.display()))?,
        );
    }
    let (table_overlap, table_buckets) = table_counts(&rows);
    let plan_buckets = match &src.plan {
        Some(p) => plan_counts(p)?,
        None => Vec::new(),
    };
    let gallery = gallery_from_shards(&sets, &checks, src.worst)?;
    let input = ReportInput {
        title: src.title.clone(),
        scenes,
        checks,
        gallery,
        table_overlap,
        table_buckets,
        plan_buckets,
    };
    Ok(write_report(out, &input)?)
}

fn build_synth(args: &ReportArgs, rig: &str, checks: Vec<PairCheck>) -> anyhow::Result<String> {
    let s = args.synth.build(rig)?;
    let mut gallery = Vec::new();
    for i in worst_pairs(&checks, args.worst) {
        let c = &checks[i];
        let find = |k: &str| s.views.iter().position(|v| v.key == k);
        let (Some(a), Some(b)) = (find(&c.view_a), find(&c.view_b)) else { continue };
        let (va, vb) = (&s.views[a], &s.views[b]);
        gallery.push(GalleryItem {
            check: c.clone(),
            image_a: (va.width, va.height, s.rgb[a].clone()),
            image_b: (vb.width, vb.height, s.rgb[b].clone()),
            lines: gallery_lines(va, vb, 40),
        });
    }
    let input = ReportInput {
        title: args.title.clone(),
        scenes: scene_stats(&s.views),
        checks,
        gallery,
        ..ReportInput::default()
    };
    Ok(write_report(&args.out, &input)?)
}

/// Run `geloc report`.
pub fn run(args: ReportArgs) -> anyhow::Result<ExitCode> {
    let checks =
        read_checks(&args.check).with_context(|| format!("reading {}", args.check.display()))?;
    let md = match &args.synth.synth {
        Some(rig) => build_synth(&args, rig, checks)?,
        None => {
            let src = Sources {
                stores: args.store.clone(),
                pairs: args.pairs.clone(),
                plan: args.plan.clone(),
                shards: args.shards.clone(),
                worst: args.worst,
                title: args.title.clone(),
            };
            build(&args.out, checks, &src)?
        }
    };
    print!("{md}");
    eprintln!("wrote {}", args.out.join("report.html").display());
    Ok(ExitCode::SUCCESS)
}
