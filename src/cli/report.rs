//! `geloc report`: the offline HTML QA report (inline SVG plots, embedded images) and its
//! parquet tables, from a `geloc check` table plus the views (training shards or the same
//! synthetic scene); prints the markdown summary.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use geloc_qa::report::{
    gallery_lines, scene_stats, worst_pairs, write_report, GalleryItem, ReportInput,
};
use geloc_qa::table::read_checks;

use super::check::{load, SynthOpts};

const AFTER_HELP: &str = "\
Examples:
  geloc report --shards train/manifest.json --check qa/checks.parquet --out report/
  geloc report --synth orbit --frames 12 --check qa/checks.parquet --out report/

Output: DIR/report.html (one self-contained file: no scripts, no network) and one parquet
table per plot beside it (scenes, overlap_bins, buckets, flags, error_hist, auc, worst,
checks). The view store's ingest statistics (skipped views and reasons) are not wired yet:
the scene table reports the views present in the shards.

Exit codes: 0 ok, 2 bad usage or bad input.";

/// Arguments of `geloc report`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct ReportArgs {
    /// Training-shard set manifest (views and images).
    #[arg(long, required_unless_present = "synth")]
    shards: Option<PathBuf>,
    /// Pair list used by `geloc check` (`view_a view_b` per line).
    #[arg(long)]
    pairs: Option<PathBuf>,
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

/// Run `geloc report`.
pub fn run(args: ReportArgs) -> anyhow::Result<ExitCode> {
    let checks =
        read_checks(&args.check).with_context(|| format!("reading {}", args.check.display()))?;
    let l = load(args.shards.as_ref(), args.pairs.as_ref(), None, 0, None, &args.synth)?;
    let mut gallery = Vec::new();
    for i in worst_pairs(&checks, args.worst) {
        let c = &checks[i];
        let find = |k: &str| l.views.iter().position(|v| v.key == k);
        let (Some(a), Some(b)) = (find(&c.view_a), find(&c.view_b)) else { continue };
        let img = |j: usize| -> Option<(usize, usize, Vec<u8>)> {
            let v = &l.views[j];
            l.rgb.get(j).map(|rgb| (v.width, v.height, rgb.clone()))
        };
        let (Some(ia), Some(ib)) = (img(a), img(b)) else { continue };
        gallery.push(GalleryItem {
            check: c.clone(),
            image_a: ia,
            image_b: ib,
            lines: gallery_lines(&l.views[a], &l.views[b], 40),
        });
    }
    let mut seen = std::collections::BTreeSet::new();
    let uniq: Vec<_> = l.views.iter().filter(|v| seen.insert(v.key.clone())).cloned().collect();
    let input = ReportInput { title: args.title, scenes: scene_stats(&uniq), checks, gallery };
    let md = write_report(&args.out, &input)?;
    print!("{md}");
    eprintln!("wrote {}", args.out.join("report.html").display());
    Ok(ExitCode::SUCCESS)
}
