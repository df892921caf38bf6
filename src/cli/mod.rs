//! Subcommand definitions and dispatch. Each subcommand lives in its own module.
//!
//! Exit codes: 0 ok, 1 a check failed, 2 bad usage or bad input (clap uses 2 for usage).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod build;
mod check;
mod demo;
mod ingest;
mod merge;
mod pairs;
mod partition;
mod plan;
mod pnp;
mod report;
mod shard;
mod synth;

/// Exit code for a failed check.
#[allow(dead_code)]
pub const EXIT_CHECK_FAILED: u8 = 1;
/// Exit code for bad usage or bad input.
pub const EXIT_BAD_INPUT: u8 = 2;

/// geloc: turn camera datasets with ground-truth depth into validated training data for
/// relative camera pose regression (GeLoc3R).
#[derive(Debug, Parser)]
#[command(name = "geloc", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole pipeline on small synthetic data (the README's first command).
    Demo(demo::DemoArgs),
    /// Read a dataset's raw release and write a view store (docs/VIEW_STORE.md).
    Ingest(ingest::IngestArgs),
    /// Render a synthetic scene with exact ground truth (RGB, depth, K, world_from_cam).
    Synth(synth::SynthArgs),
    /// Inspect or verify shard files and shard sets (docs/FORMAT.md).
    Shard(shard::ShardArgs),
    /// Build training shards (docs/TRAINING_SHARDS.md) from view stores and pair tables.
    Build(build::BuildArgs),
    /// Solve PnP problems of a PNPB file with the weighted RANSAC (paper or robust mode).
    Pnp(pnp::PnpArgs),
    /// Mine covisible pairs from a view store or import DUSt3R-family pair files.
    Pairs(pairs::PairsArgs),
    /// Epoch plans of a pair mixture: which pairs each rank gets at each step.
    Plan(plan::PlanArgs),
    /// Check pairs: overlap, depth consistency, GCR applicability, pose recovery, flags.
    Check(check::CheckArgs),
    /// Offline HTML QA report (inline SVG plots) and parquet tables from a check.
    Report(report::ReportArgs),
    /// Combine the outputs of `--partition i/N` runs into a single run's (docs/SCALE.md).
    Merge(merge::MergeArgs),
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Demo(args) => demo::run(args),
        Command::Ingest(args) => ingest::run(args),
        Command::Synth(args) => synth::run(args),
        Command::Shard(args) => shard::run(args),
        Command::Pnp(args) => pnp::run(args),
        Command::Build(args) => build::run(args),
        Command::Pairs(args) => pairs::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Check(args) => check::run(args),
        Command::Report(args) => report::run(args),
        Command::Merge(args) => merge::run(args),
    }
}
