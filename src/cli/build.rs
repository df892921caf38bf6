//! `geloc build`: training shards (docs/TRAINING_SHARDS.md) from view stores and pair tables.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use geloc_core::Partition;
use geloc_train::pair_table::TablePairs;
use geloc_train::store_source::StoreViews;
use geloc_train::{build, BuildOptions, CoverPolicy, PointsDType, Subsampling};

const AFTER_HELP: &str = "\
Example:
  geloc build --store stores/co3d --store stores/re10k --pairs pairs/co3d.parquet \\
      --pairs pairs/re10k.parquet --out shards/train --partition 0/4

Builds one record per view used by the pairs: the view resized with DUSt3R's pipeline to
cover the largest bucket it serves (one JPEG), its stride-8 camera-frame points, K,
world_from_cam, ids and flags. Every bucket is a grid-aligned crop of that image. Views whose
aspect ratio does not match a bucket are cover-and-cropped (default) or, with
--policy not-served:F, not served when more than fraction F of the covered area would be
cropped. --partition i/N builds only the scenes with xxh3(dataset/scene) % N == i into its
own --out (plus partition.json, which records --shard-bytes); `geloc merge build --out
SHARDS PART...` combines them byte-identically to a single build (docs/SCALE.md). A rerun
after an interruption keeps the completed shards and continues. Memory does not grow with
the dataset: pairs are read and views built scene by scene (docs/TRAINING_SHARDS.md).

Exit codes: 0 ok, 2 bad usage or bad input.";

/// Key of the target shard size in the `data` member of a build's `partition.json`.
pub const MERGE_SHARD_BYTES: &str = "shard_bytes";
/// Key of the shard file prefix in the `data` member of a build's `partition.json`.
pub const MERGE_PREFIX: &str = "prefix";

/// Points precision.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum PointsArg {
    /// IEEE binary32.
    F32,
    /// IEEE binary16.
    F16,
}

/// Arguments of `geloc build`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct BuildArgs {
    /// View store directory (repeat for several datasets).
    #[arg(long, required = true)]
    store: Vec<PathBuf>,
    /// Pair table (parquet, geloc_pairs_v1; repeatable).
    #[arg(long, required = true)]
    pairs: Vec<PathBuf>,
    /// Output shard set directory.
    #[arg(long)]
    out: PathBuf,
    /// Build partition i of N (by scene; see docs/SCALE.md).
    #[arg(long, default_value = "0/1", value_parser = super::partition::parse,
          long_help = super::partition::HELP)]
    partition: Partition,
    /// Aspect-ratio policy: cover-and-crop or not-served:F (F = largest cropped fraction).
    #[arg(long, default_value = "cover-and-crop")]
    policy: String,
    /// Points precision.
    #[arg(long, value_enum, default_value_t = PointsArg::F32)]
    points: PointsArg,
    /// JPEG quality of the canonical images (1..=100; default 90 as DUSt3R's preprocessing
    /// writes; docs/TRAINING_SHARDS.md has the measured PSNR and decode time per setting).
    #[arg(long, default_value_t = 90)]
    jpeg_quality: u8,
    /// JPEG chroma subsampling of the canonical images: `4:2:0` (default, half the
    /// coefficients to decode) or `4:4:4` (full-resolution chroma).
    #[arg(long, default_value = "4:2:0", value_parser = parse_subsampling)]
    jpeg_subsampling: Subsampling,
    /// Target shard size in bytes.
    #[arg(long, default_value_t = 256 << 20)]
    shard_bytes: u64,
}

fn parse_subsampling(s: &str) -> anyhow::Result<Subsampling> {
    s.parse::<Subsampling>().map_err(|e| anyhow::anyhow!("--jpeg-subsampling {s:?}: {e}"))
}

fn parse_policy(s: &str) -> anyhow::Result<CoverPolicy> {
    if s == "cover-and-crop" {
        return Ok(CoverPolicy::CoverAndCrop);
    }
    let f = s
        .strip_prefix("not-served:")
        .with_context(|| format!("--policy {s:?}: expected cover-and-crop or not-served:F"))?;
    let max_discard: f64 = f.parse().with_context(|| format!("--policy {s:?}: bad fraction"))?;
    if !(0.0..1.0).contains(&max_discard) {
        bail!("--policy {s:?}: the fraction must be in [0, 1)");
    }
    Ok(CoverPolicy::NotServed { max_discard })
}

/// Run `geloc build`.
pub fn run(args: BuildArgs) -> anyhow::Result<ExitCode> {
    let mut opts = BuildOptions {
        policy: parse_policy(&args.policy)?,
        points: match args.points {
            PointsArg::F32 => PointsDType::F32,
            PointsArg::F16 => PointsDType::F16,
        },
        jpeg_quality: args.jpeg_quality,
        jpeg_subsampling: args.jpeg_subsampling,
        partition: (args.partition.index(), args.partition.count()),
        ..BuildOptions::default()
    };
    opts.set.target_shard_bytes = args.shard_bytes;
    let views = StoreViews::open(&args.store).context("opening the view stores")?;
    let pairs = TablePairs::new(&args.pairs);
    // The marker first: a committed partition output always says which partition it is,
    // and records what `geloc merge build` needs to write the single build's shards.
    let merge_data = serde_json::json!({
        MERGE_SHARD_BYTES: opts.set.target_shard_bytes,
        MERGE_PREFIX: opts.set.prefix,
    });
    super::partition::write_marker_with(&args.out, "build", args.partition, Some(merge_data))?;
    let s = build(&views, &pairs, &args.out, &opts)
        .with_context(|| format!("building training shards in {}", args.out.display()))?;
    eprintln!(
        "geloc build: {} views written, {} resumed, {} not served, {} scenes, {} pairs, {} \
         (pair, bucket) dropped by the policy; {} shards in {}",
        s.views_written,
        s.views_resumed,
        s.views_not_served,
        s.scenes,
        s.pairs,
        s.pair_buckets_dropped,
        s.manifest.shards.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policies_parse() {
        assert_eq!(parse_policy("cover-and-crop").unwrap(), CoverPolicy::CoverAndCrop);
        assert_eq!(
            parse_policy("not-served:0.25").unwrap(),
            CoverPolicy::NotServed { max_discard: 0.25 }
        );
        assert!(parse_policy("not-served:1.5").is_err() && parse_policy("crop").is_err());
    }
}
