//! `geloc merge <stage>`: combine the outputs of the N `--partition i/N` runs of a stage
//! into the output a single run writes, byte for byte (docs/SCALE.md). One subcommand per
//! stage, because each stage's output is different: view stores (`ingest`), pair-table
//! directories (`pairs`), training-shard sets (`build`) and checker outputs (`check`).
//!
//! Every merge first checks that it was given exactly the partitions 0..N of one N (from
//! `store.json` or `partition.json`), then delegates to the owning crate:
//! [`geloc_ingest::run::merge::merge_stores`], [`geloc_pairs::table::merge_tables`],
//! [`geloc_train::merge::merge_sets`]; the checker's table is re-sorted and its summary
//! recomputed from all rows with the QA config.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use geloc_core::Partition;
use geloc_qa::shards::{Note, ShardRun};
use geloc_qa::PairCheck;
use serde_json::json;

use super::partition::{check_complete, read_marker, read_marker_with, write_marker_with};

const AFTER_HELP: &str = "\
Examples (N = 4 partitions, one directory per partition):
  geloc merge ingest --out stores/megadepth stores/part-*/megadepth
  geloc merge pairs  --out pairs pairs/part-*
  geloc merge build  --out train train/part-*          (shard size: from partition.json)
  geloc merge check  --out qa qa/part-* [--config qa.toml]

Each merge needs every partition 0..N-1 exactly once (any order) and refuses anything else:
a missing or duplicate partition, partitions of different N, inputs of another
configuration, an incomplete output. The result is byte-identical to a single run of the
stage without --partition. --out must not be one of the inputs; an interrupted merge is
resumed by rerunning it (completed shards are kept). See docs/SCALE.md.

Exit codes: 0 ok; 1 (check only) a QA gate is exceeded on the merged pairs; 2 bad usage or
bad input.";

/// Arguments of `geloc merge`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct MergeArgs {
    #[command(subcommand)]
    stage: Stage,
}

#[derive(Debug, Subcommand)]
enum Stage {
    /// Merge the view stores of `geloc ingest --partition i/N` (one dataset).
    #[command(after_help = AFTER_HELP)]
    Ingest(Common),
    /// Merge the pair-table directories of `geloc pairs mine|import --partition i/N`.
    #[command(after_help = AFTER_HELP)]
    Pairs(Common),
    /// Merge the training-shard sets of `geloc build --partition i/N`.
    #[command(after_help = AFTER_HELP)]
    Build(BuildMerge),
    /// Merge the checker outputs of `geloc check --partition i/N`.
    #[command(after_help = AFTER_HELP)]
    Check(CheckMerge),
}

#[derive(Debug, Args)]
struct Common {
    /// Output directory (created; must not be an input).
    #[arg(long)]
    out: PathBuf,
    /// The partition output directories (all N of them, any order).
    #[arg(required = true, value_name = "PART_DIR")]
    parts: Vec<PathBuf>,
}

#[derive(Debug, Args)]
struct BuildMerge {
    #[command(flatten)]
    common: Common,
    /// Target shard size in bytes given to `geloc build` (default: the value the
    /// partitions' partition.json records; needed only for outputs that record none).
    #[arg(long)]
    shard_bytes: Option<u64>,
}

#[derive(Debug, Args)]
struct CheckMerge {
    #[command(flatten)]
    common: Common,
    /// QA config (TOML) given to `geloc check` (gates of the merged summary).
    #[arg(long)]
    config: Option<PathBuf>,
}

/// Run `geloc merge`.
pub fn run(args: MergeArgs) -> anyhow::Result<ExitCode> {
    match args.stage {
        Stage::Ingest(c) => ingest(&c),
        Stage::Pairs(c) => pairs(&c),
        Stage::Build(b) => build(&b),
        Stage::Check(c) => check(&c),
    }
}

fn refuse_out_in_inputs(c: &Common) -> anyhow::Result<()> {
    let out = std::path::absolute(&c.out)?;
    for p in &c.parts {
        if std::path::absolute(p)? == out {
            bail!("--out {} is one of the inputs", c.out.display());
        }
    }
    Ok(())
}

/// The partitions of `stage` recorded in the inputs, checked to be exactly 0..N.
fn partitions(c: &Common, stage: &str) -> anyhow::Result<Vec<Partition>> {
    refuse_out_in_inputs(c)?;
    let parts: Vec<Partition> =
        c.parts.iter().map(|d| read_marker(d, stage)).collect::<anyhow::Result<_>>()?;
    let dirs: Vec<&Path> = c.parts.iter().map(PathBuf::as_path).collect();
    check_complete(&parts, &dirs)?;
    Ok(parts)
}

fn ingest(c: &Common) -> anyhow::Result<ExitCode> {
    refuse_out_in_inputs(c)?;
    let rep = geloc_ingest::run::merge::merge_stores(&c.parts, &c.out, true)?;
    println!(
        "{}: merged {} partitions: {} views in {} scenes -> {}",
        rep.meta.dataset,
        rep.partitions,
        rep.meta.views,
        rep.meta.scenes.len(),
        c.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn parquet_names(dir: &Path) -> anyhow::Result<Vec<String>> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if name.ends_with(".parquet") {
            v.push(name);
        }
    }
    v.sort();
    Ok(v)
}

fn pairs(c: &Common) -> anyhow::Result<ExitCode> {
    let parts = partitions(c, "pairs")?;
    let names = parquet_names(&c.parts[0])?;
    for d in &c.parts[1..] {
        if parquet_names(d)? != names {
            bail!(
                "{} and {} hold different pair tables ({:?} vs {:?}); every partition must run \
                 the same pairs commands",
                c.parts[0].display(),
                d.display(),
                names,
                parquet_names(d)?
            );
        }
    }
    std::fs::create_dir_all(&c.out).with_context(|| format!("creating {}", c.out.display()))?;
    for name in &names {
        let inputs: Vec<PathBuf> = c.parts.iter().map(|d| d.join(name)).collect();
        let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
        let n = geloc_pairs::table::merge_tables(&refs, &c.out.join(name))?;
        println!("{n} pairs -> {}", c.out.join(name).display());
    }
    println!("merged {} partitions of {} tables", parts.len(), names.len());
    Ok(ExitCode::SUCCESS)
}

/// The shard options the partitions were built with: what their markers record (all equal),
/// checked against `--shard-bytes` when both are given.
fn build_set_options(b: &BuildMerge) -> anyhow::Result<geloc_shard::SetOptions> {
    use super::build::{MERGE_PREFIX, MERGE_SHARD_BYTES};
    let mut set = geloc_train::BuildOptions::default().set;
    let mut recorded: Option<(u64, String, &Path)> = None;
    for d in &b.common.parts {
        let (_, data) = read_marker_with(d, "build")?;
        let bytes = data.get(MERGE_SHARD_BYTES).and_then(serde_json::Value::as_u64);
        let prefix = data.get(MERGE_PREFIX).and_then(serde_json::Value::as_str);
        let Some(bytes) = bytes else {
            if b.shard_bytes.is_none() {
                bail!(
                    "{}: its partition.json does not record the build's shard size (a 0/1 \
                     build or an older geloc): pass the --shard-bytes given to geloc build",
                    d.display()
                );
            }
            continue;
        };
        let prefix = prefix.unwrap_or(&set.prefix).to_owned();
        match &recorded {
            Some((b0, p0, d0)) if (*b0, p0.as_str()) != (bytes, prefix.as_str()) => bail!(
                "{} was built with shard size {bytes} and prefix {prefix:?}, {} with {b0} and \
                 {p0:?}: partitions must be built with the same options",
                d.display(),
                d0.display()
            ),
            Some(_) => {}
            None => recorded = Some((bytes, prefix, d.as_path())),
        }
    }
    match (&recorded, b.shard_bytes) {
        (Some((r, _, d)), Some(f)) if *r != f => bail!(
            "--shard-bytes {f} differs from the {r} that {} records (built with geloc build \
             --shard-bytes {r})",
            d.join(super::partition::MARKER).display()
        ),
        (Some((r, p, _)), _) => {
            set.target_shard_bytes = *r;
            set.prefix.clone_from(p);
        }
        (None, Some(f)) => set.target_shard_bytes = f,
        (None, None) => bail!("no partition output records the shard size: pass --shard-bytes"),
    }
    Ok(set)
}

fn build(b: &BuildMerge) -> anyhow::Result<ExitCode> {
    let parts = partitions(&b.common, "build")?;
    let set = build_set_options(b)?;
    let inputs: Vec<(PathBuf, Partition)> = b.common.parts.iter().cloned().zip(parts).collect();
    let m = geloc_train::merge::merge_sets(&inputs, &b.common.out, set)?;
    println!(
        "merged {} partitions: {} views in {} shards -> {}",
        inputs.len(),
        m.record_count,
        m.shards.len(),
        b.common.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The marker of a `geloc check --partition` output: the partition and the run's notes
/// (skipped pairs, table mismatches), which the merged summary lists.
pub fn write_check_marker(dir: &Path, part: Partition, run: &ShardRun) -> anyhow::Result<()> {
    let notes = |v: &[Note]| -> serde_json::Value {
        v.iter().map(|n| json!([n.view_a, n.view_b, n.reason])).collect()
    };
    let data = json!({"skipped": notes(&run.skipped), "mismatches": notes(&run.mismatches)});
    write_marker_with(dir, "check", part, Some(data))
}

fn read_notes(v: &serde_json::Value, key: &str, dir: &Path) -> anyhow::Result<Vec<Note>> {
    let bad =
        || format!("{}: partition.json: data.{key} is not a list of [a, b, reason]", dir.display());
    let Some(list) = v.get(key).and_then(serde_json::Value::as_array) else { bail!(bad()) };
    list.iter()
        .map(|n| {
            let s = |i: usize| n.get(i).and_then(serde_json::Value::as_str).map(str::to_owned);
            match (s(0), s(1), s(2)) {
                (Some(view_a), Some(view_b), Some(reason)) => Ok(Note { view_a, view_b, reason }),
                _ => bail!(bad()),
            }
        })
        .collect()
}

fn check(c: &CheckMerge) -> anyhow::Result<ExitCode> {
    let cc = &c.common;
    refuse_out_in_inputs(cc)?;
    let mut parts = Vec::new();
    let mut run = ShardRun::default();
    for d in &cc.parts {
        let (p, data) = read_marker_with(d, "check")?;
        if p.is_all() && cc.parts.len() == 1 {
            // A single unpartitioned output is already the merged result.
            std::fs::create_dir_all(&cc.out)?;
            for f in ["checks.parquet", "summary.md"] {
                std::fs::copy(d.join(f), cc.out.join(f))
                    .with_context(|| format!("copying {}", d.join(f).display()))?;
            }
            println!("one unpartitioned input: copied to {}", cc.out.display());
            let checks = geloc_qa::table::read_checks(&cc.out.join("checks.parquet"))?;
            let cfg = super::check::config(c.config.as_ref())?;
            let pass = geloc_qa::check::gate_failures(&checks, &cfg).is_empty();
            return Ok(if pass {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(super::EXIT_CHECK_FAILED)
            });
        }
        run.skipped.extend(read_notes(&data, "skipped", d)?);
        run.mismatches.extend(read_notes(&data, "mismatches", d)?);
        parts.push(p);
    }
    let dirs: Vec<&Path> = cc.parts.iter().map(PathBuf::as_path).collect();
    check_complete(&parts, &dirs)?;
    let mut checks: Vec<PairCheck> = Vec::new();
    for d in &cc.parts {
        let p = d.join("checks.parquet");
        checks.extend(
            geloc_qa::table::read_checks(&p).with_context(|| format!("reading {}", p.display()))?,
        );
    }
    checks.sort_by(|a, b| (&a.view_a, &a.view_b).cmp(&(&b.view_a, &b.view_b)));
    if let Some(w) =
        checks.windows(2).find(|w| (&w[0].view_a, &w[0].view_b) == (&w[1].view_a, &w[1].view_b))
    {
        bail!("pair {} {} is in two partitions", w[1].view_a, w[1].view_b);
    }
    run.skipped.sort();
    run.mismatches.sort();
    let notes = super::check::run_notes(&run);
    let cfg = super::check::config(c.config.as_ref())?;
    let (md, pass) = super::check::write_outputs(&cc.out, &checks, &notes, &cfg)?;
    print!("{md}");
    println!("merged {} partitions: {} pairs -> {}", parts.len(), checks.len(), cc.out.display());
    Ok(if pass { ExitCode::SUCCESS } else { ExitCode::from(super::EXIT_CHECK_FAILED) })
}
