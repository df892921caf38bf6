//! `geloc check`: the per-pair data checker (geloc-qa) over training shards or a synthetic
//! scene; writes `checks.parquet` and `summary.md`, prints the summary, exits 1 when a gate
//! of the QA config is exceeded.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};
use geloc_qa::check::{check_pairs, gate_failures, TableEntry};
use geloc_qa::inputs::{common_bucket, consecutive_pairs, read_pair_list, sample};
use geloc_qa::synthetic::{synth_set, Fault};
use geloc_qa::{GridView, PairCheck, QaConfig};
use geloc_train::TrainSet;

const AFTER_HELP: &str = "\
Examples:
  geloc check --shards train/manifest.json --sample 1000 --seed 1 --out qa/
  geloc check --synth orbit --frames 12 --out qa/            (synthetic, exact ground truth)
  geloc check --synth orbit --fault w2c --out qa-w2c/        (inject a fault: exits 1)

Pairs: --pairs FILE lists `view_a view_b` keys per line; without it, consecutive views of
each scene. Each pair is checked at the largest bucket both views serve (--bucket to force).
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
    /// Pair list (`view_a view_b` per line).
    #[arg(long)]
    pairs: Option<PathBuf>,
    /// Check a seeded sample of N pairs.
    #[arg(long)]
    sample: Option<usize>,
    /// Seed of the sample.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Bucket short side to check at (default: the largest both views serve).
    #[arg(long)]
    bucket: Option<usize>,
    /// QA config (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    synth: SynthOpts,
}

/// Views and pair indices to check.
pub struct Loaded {
    /// Views.
    pub views: Vec<GridView>,
    /// RGB per view (synthetic) or empty.
    pub rgb: Vec<Vec<u8>>,
    /// (a, b, bucket) indices into `views`.
    pub pairs: Vec<(usize, usize, u32)>,
}

fn load_shards(
    path: &PathBuf,
    pairs: Option<&PathBuf>,
    n: Option<usize>,
    seed: u64,
    bucket: Option<usize>,
) -> anyhow::Result<Loaded> {
    let set = TrainSet::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut ids = match pairs {
        Some(p) => read_pair_list(p)?
            .into_iter()
            .map(|(a, b)| Ok((set.id_of(&a)?, set.id_of(&b)?)))
            .collect::<anyhow::Result<Vec<_>>>()?,
        None => consecutive_pairs(&set)?,
    };
    if let Some(n) = n {
        ids = sample(&ids, n, seed);
    }
    let mut views = Vec::new();
    let mut rgb = Vec::new();
    let mut out = Vec::new();
    for (a, b) in ids {
        let (ia, ib) = (set.info(a)?, set.info(b)?);
        let Some(short) = bucket.or_else(|| common_bucket(&ia, &ib)) else {
            eprintln!("skipping {} {}: no common bucket", ia.key, ib.key);
            continue;
        };
        let (va, vb) = (set.view(a, short)?, set.view(b, short)?);
        views.push(GridView::from_sample(&va)?);
        views.push(GridView::from_sample(&vb)?);
        rgb.push(va.rgb);
        rgb.push(vb.rgb);
        out.push((views.len() - 2, views.len() - 1, u32::try_from(short)?));
    }
    Ok(Loaded { views, rgb, pairs: out })
}

/// Load what `geloc check` checks.
pub fn load(
    shards: Option<&PathBuf>,
    pairs: Option<&PathBuf>,
    n: Option<usize>,
    seed: u64,
    bucket: Option<usize>,
    synth: &SynthOpts,
) -> anyhow::Result<Loaded> {
    if let Some(rig) = &synth.synth {
        let s = synth.build(rig)?;
        let mut p: Vec<(usize, usize, u32)> =
            s.chain(1).into_iter().map(|(a, b)| (a, b, synth.height as u32)).collect();
        if let Some(n) = n {
            p = sample(&p, n, seed);
        }
        return Ok(Loaded { views: s.views, rgb: s.rgb, pairs: p });
    }
    let path = shards.context("--shards or --synth is required")?;
    load_shards(path, pairs, n, seed, bucket)
}

/// Load the QA config (defaults without a file).
pub fn config(path: Option<&PathBuf>) -> anyhow::Result<QaConfig> {
    Ok(match path {
        Some(p) => QaConfig::from_file(p)?,
        None => QaConfig::default(),
    })
}

/// Run `geloc check`.
pub fn run(args: CheckArgs) -> anyhow::Result<ExitCode> {
    let cfg = config(args.config.as_ref())?;
    let l = load(
        args.shards.as_ref(),
        args.pairs.as_ref(),
        args.sample,
        args.seed,
        args.bucket,
        &args.synth,
    )?;
    let jobs: Vec<(&GridView, &GridView, u32, Option<TableEntry>)> =
        l.pairs.iter().map(|&(a, b, s)| (&l.views[a], &l.views[b], s, None)).collect();
    let mut checks: Vec<PairCheck> = check_pairs(&jobs, &cfg)?;
    checks.sort_by(|a, b| (&a.view_a, &a.view_b).cmp(&(&b.view_a, &b.view_b)));
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    geloc_qa::table::write_checks(&args.out.join("checks.parquet"), &checks)?;
    let fails = gate_failures(&checks, &cfg);
    let mut md = geloc_qa::report::markdown_summary(&checks)?;
    for (f, got, max) in &fails {
        md.push_str(&format!(
            "GATE EXCEEDED: {} on {:.4} of pairs (allowed {max})\n",
            f.name(),
            got
        ));
    }
    std::fs::write(args.out.join("summary.md"), &md)
        .with_context(|| format!("writing {}", args.out.join("summary.md").display()))?;
    print!("{md}");
    Ok(if fails.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(super::EXIT_CHECK_FAILED) })
}
