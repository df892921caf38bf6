//! `geloc check`: the per-pair data checker (geloc-qa) over training shards (pairs from pair
//! tables, pair lists or consecutive views) or a synthetic scene; writes `checks.parquet` and
//! `summary.md`, prints the summary, exits 1 when a gate of the QA config is exceeded.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};
use geloc_qa::check::{check_pairs, gate_failures, TableEntry};
use geloc_qa::inputs::{read_pair_list, sample};
use geloc_qa::shards::{
    check_shard_pairs, consecutive_requests, is_parquet, key_requests, table_requests, PairRequest,
    ShardRun,
};
use geloc_qa::synthetic::{synth_set, Fault};
use geloc_qa::{GridView, PairCheck, QaConfig};
use geloc_train::TrainSet;

const AFTER_HELP: &str = "\
Examples:
  geloc check --shards train/manifest.json --pairs pairs/co3d.parquet --out qa/
  geloc check --shards train/manifest.json --sample 1000 --seed 1 --out qa/
  geloc check --synth orbit --frames 12 --out qa/            (synthetic, exact ground truth)
  geloc check --synth orbit --fault w2c --out qa-w2c/        (inject a fault: exits 1)

Pairs: --pairs FILE (repeatable) is a parquet pair table (geloc_pairs_v1; its rows are
checked against the shards and flagged table_mismatch when a view is missing, no bucket of
the row is served, or the recorded overlaps differ from the recomputed ones) or a text list
of `view_a view_b` keys per line; without it, consecutive views of each scene. Each pair is
checked at the largest bucket both views serve (of the row's buckets; --bucket to force).
Thresholds, perturbation protocol and gates: --config qa.toml (docs/QA.md; defaults apply
to missing keys). Output: DIR/checks.parquet (schema geloc_check_v1) and DIR/summary.md.

Exit codes: 0 all gates pass, 1 a gate is exceeded, 2 bad usage or bad input.";

/// A fault to inject into synthetic data (demonstration and tests).
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FaultArg {
    /// Correct data.
    None,
    /// World-to-camera poses read as camera-to-world.
    W2c,
    /// Depth in millimetres read as metres.
    Mm,
    /// Intrinsics of a 2x larger image.
    WrongK,
    /// Principal point 0.5 px off.
    Pp05,
    /// Principal point 10 px off.
    Pp10,
    /// Frame 3's depth map corrupted.
    CorruptDepth,
    /// Depth of the next frame.
    OffByOne,
}

impl FaultArg {
    fn fault(self) -> Fault {
        match self {
            FaultArg::None => Fault::None,
            FaultArg::W2c => Fault::WorldToCamera,
            FaultArg::Mm => Fault::DepthMillimetres,
            FaultArg::WrongK => Fault::WrongResolutionK,
            FaultArg::Pp05 => Fault::PrincipalOffset(0.5),
            FaultArg::Pp10 => Fault::PrincipalOffset(10.0),
            FaultArg::CorruptDepth => Fault::CorruptDepth(3),
            FaultArg::OffByOne => Fault::DepthOffByOne,
        }
    }
}

/// Synthetic-scene options shared by `geloc check` and `geloc report`.
#[derive(Debug, Clone, Args)]
pub struct SynthOpts {
    /// Use a synthetic geloc-synth scene instead of shards (rig name: orbit, indoor, drive,
    /// scattered, walk, stereo).
    #[arg(long)]
    pub synth: Option<String>,
    /// Synthetic frames.
    #[arg(long, default_value_t = 12)]
    pub frames: usize,
    /// Synthetic image width.
    #[arg(long, default_value_t = 256)]
    pub width: usize,
    /// Synthetic image height.
    #[arg(long, default_value_t = 192)]
    pub height: usize,
    /// Synthetic scene seed.
    #[arg(long, default_value_t = 7)]
    pub scene_seed: u64,
    /// Fault injected into the synthetic views.
    #[arg(long, value_enum, default_value_t = FaultArg::None)]
    pub fault: FaultArg,
}

impl SynthOpts {
    /// Render the synthetic views (and images).
    pub fn build(&self, rig: &str) -> anyhow::Result<geloc_qa::synthetic::SynthSet> {
        let r: geloc_synth::Rig = rig.parse().map_err(|e| anyhow::anyhow!("--synth: {e}"))?;
        let metric = !matches!(r, geloc_synth::Rig::Orbit | geloc_synth::Rig::Scattered);
        Ok(synth_set(
            &format!("synth_{rig}"),
            "scene0",
            r,
            self.frames,
            self.width,
            self.height,
            self.scene_seed,
            metric,
            self.fault.fault(),
        )?)
    }
}

/// Arguments of `geloc check`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct CheckArgs {
    /// Training-shard set manifest.
    #[arg(long, required_unless_present = "synth")]
    shards: Option<PathBuf>,
    /// Pair table (parquet) or pair list (`view_a view_b` per line); repeatable.
    #[arg(long)]
    pairs: Vec<PathBuf>,
    /// Check a seeded sample of N pairs.
    #[arg(long)]
    sample: Option<usize>,
    /// Seed of the sample.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Bucket short side to check at (default: the largest both views serve).
    #[arg(long)]
    bucket: Option<usize>,
    /// QA config (TOML; manifests/qa.toml lists every key with its default).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    synth: SynthOpts,
    /// Check only the pairs whose view a is in a scene of partition i of N (docs/SCALE.md).
    #[arg(long, default_value = "0/1", value_parser = super::partition::parse,
          long_help = super::partition::HELP)]
    partition: geloc_core::Partition,
}

/// The pairs named by `--pairs` files (pair tables and pair lists), or consecutive views.
pub fn requests(set: &TrainSet, pairs: &[PathBuf]) -> anyhow::Result<Vec<PairRequest>> {
    if pairs.is_empty() {
        return Ok(consecutive_requests(set)?);
    }
    let mut out = Vec::new();
    for p in pairs {
        if is_parquet(p)? {
            out.extend(table_requests(std::slice::from_ref(p))?);
        } else {
            out.extend(key_requests(read_pair_list(p)?));
        }
    }
    Ok(out)
}

/// Check the pairs of a training-shard set (optionally a seeded sample of `n`) whose view a
/// is in a scene of partition `part` (after sampling, so every partition samples the same
/// list; docs/SCALE.md).
pub fn check_shards(
    shards: &PathBuf,
    pairs: &[PathBuf],
    n: Option<usize>,
    seed: u64,
    bucket: Option<usize>,
    part: geloc_core::Partition,
    cfg: &QaConfig,
) -> anyhow::Result<ShardRun> {
    let set = TrainSet::open(shards).with_context(|| format!("opening {}", shards.display()))?;
    let mut reqs = requests(&set, pairs)?;
    if let Some(n) = n {
        reqs = sample(&reqs, n, seed);
    }
    if !part.is_all() {
        let mut kept = Vec::with_capacity(reqs.len());
        for r in reqs {
            // Table rows name frame ids (not keys): their scene is the row's.
            let keep = match &r {
                PairRequest::Keys { view_a, .. } => {
                    part.contains_key(geloc_train::source::scene_of(view_a)?)
                }
                PairRequest::Table(row) => part.contains(&row.dataset, &row.scene),
            };
            if keep {
                kept.push(r);
            }
        }
        reqs = kept;
    }
    Ok(check_shard_pairs(&set, &reqs, bucket, cfg)?)
}

/// Check consecutive pairs of a synthetic scene (optionally a seeded sample of `n`).
pub fn check_synth(
    synth: &SynthOpts,
    rig: &str,
    n: Option<usize>,
    seed: u64,
    cfg: &QaConfig,
) -> anyhow::Result<Vec<PairCheck>> {
    let s = synth.build(rig)?;
    let mut p = s.chain(1);
    if let Some(n) = n {
        p = sample(&p, n, seed);
    }
    let short = u32::try_from(synth.height)?;
    let jobs: Vec<(&GridView, &GridView, u32, Option<TableEntry>)> =
        p.iter().map(|&(a, b)| (&s.views[a], &s.views[b], short, None)).collect();
    let mut checks = check_pairs(&jobs, cfg)?;
    checks.sort_by(|a, b| (&a.view_a, &a.view_b).cmp(&(&b.view_a, &b.view_b)));
    Ok(checks)
}

/// Load the QA config (defaults without a file).
pub fn config(path: Option<&PathBuf>) -> anyhow::Result<QaConfig> {
    Ok(match path {
        Some(p) => QaConfig::from_file(p)?,
        None => QaConfig::default(),
    })
}

/// Write `DIR/checks.parquet` and `DIR/summary.md` (summary, notes, exceeded gates); returns
/// the markdown and whether every gate passed.
pub fn write_outputs(
    out: &std::path::Path,
    checks: &[PairCheck],
    notes: &[String],
    cfg: &QaConfig,
) -> anyhow::Result<(String, bool)> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    geloc_qa::table::write_checks(&out.join("checks.parquet"), checks)?;
    let fails = gate_failures(checks, cfg);
    let mut md = geloc_qa::report::markdown_summary(checks)?;
    const SHOWN: usize = 20;
    if !notes.is_empty() {
        md.push('\n');
        for n in notes.iter().take(SHOWN) {
            md.push_str(&format!("- {n}\n"));
        }
        if notes.len() > SHOWN {
            md.push_str(&format!("- ... and {} more\n", notes.len() - SHOWN));
        }
        md.push('\n');
    }
    for (f, got, max) in &fails {
        md.push_str(&format!(
            "GATE EXCEEDED: {} on {:.4} of pairs (allowed {max})\n",
            f.name(),
            got
        ));
    }
    // Through a temporary and a rename, like every other output: never a partial summary.
    let path = out.join("summary.md");
    let tmp = out.join("summary.md.tmp");
    std::fs::write(&tmp, &md).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
    Ok((md, fails.is_empty()))
}

/// The notes of a shard run, as summary lines.
pub fn run_notes(run: &ShardRun) -> Vec<String> {
    let skipped =
        run.skipped.iter().map(|n| format!("skipped {} {}: {}", n.view_a, n.view_b, n.reason));
    let mism = run
        .mismatches
        .iter()
        .map(|n| format!("table_mismatch {} {}: {}", n.view_a, n.view_b, n.reason));
    skipped.chain(mism).collect()
}

/// Run `geloc check`.
pub fn run(args: CheckArgs) -> anyhow::Result<ExitCode> {
    let cfg = config(args.config.as_ref())?;
    let part = args.partition;
    anyhow::ensure!(args.synth.synth.is_none() || part.is_all(), "--partition needs --shards");
    let (checks, notes, raw) = match (&args.synth.synth, &args.shards) {
        (Some(rig), _) => {
            let c = check_synth(&args.synth, rig, args.sample, args.seed, &cfg)?;
            (c, Vec::new(), ShardRun::default())
        }
        (None, Some(shards)) => {
            let (p, n, seed, b) = (&args.pairs, args.sample, args.seed, args.bucket);
            let mut run = check_shards(shards, p, n, seed, b, part, &cfg)?;
            let notes = run_notes(&run);
            let checks = std::mem::take(&mut run.checks);
            (checks, notes, run)
        }
        (None, None) => anyhow::bail!("--shards or --synth is required"),
    };
    // A partition records its notes for `geloc merge check` (docs/SCALE.md).
    super::merge::write_check_marker(&args.out, part, &raw)?;
    let (md, pass) = write_outputs(&args.out, &checks, &notes, &cfg)?;
    print!("{md}");
    Ok(if pass { ExitCode::SUCCESS } else { ExitCode::from(super::EXIT_CHECK_FAILED) })
}
