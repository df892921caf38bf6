//! `geloc ingest`: read a dataset's raw release with its adapter and write a view store
//! (docs/VIEW_STORE.md); `--list` shows the adapters, `--dry-run` what would be read.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use geloc_ingest::manifest::DatasetManifest;
use geloc_ingest::run::{dry_run, ingest, IngestError, IngestOptions};
use geloc_ingest::store::StoreOptions;
use geloc_ingest::Registry;

use super::{EXIT_BAD_INPUT, EXIT_CHECK_FAILED};

const AFTER_HELP: &str = "\
Examples:
  geloc ingest --list
  geloc synth --layout megadepth --scenes 2 --out raw/megadepth
  geloc ingest --dataset megadepth --root raw/megadepth --out stores/megadepth \\
      --manifest manifests/megadepth.toml
  geloc ingest --dataset realestate10k --root data/re10k --out stores/re10k \\
      --scenes test/0bf152ef84195293 --dry-run
  geloc shard verify stores/megadepth        (checks every record checksum)
  geloc ingest --dataset megadepth --root raw/megadepth --out stores/part-3/megadepth \\
      --partition 3/8                         (one SLURM / Kubernetes task; docs/SCALE.md)
  geloc merge ingest --out stores/megadepth stores/part-*/megadepth

The store directory holds views-NNNNN.gshd shards, manifest.json (the commit point),
store.json (scenes, splits, flags, manifest and configuration hashes), ingest_log.json
(every skipped frame and scene with reason and file, counts per dataset, reason and scene)
and ingest_journal.jsonl (resume state). Rerunning an interrupted command resumes it; the
result is byte-identical to an uninterrupted run, whatever --threads. With --partition i/N
only the scenes with xxh3(\"<dataset>/<scene>\") % N == i are read (store.json records the
partition); `geloc merge ingest` combines the N stores into the single-run store, byte for
byte.

Environment: GELOC_DIRECT_IO=off writes the shards through the page cache (default: direct
I/O where the file system takes it, e.g. not on tmpfs); GELOC_SIMD=off runs the baseline
(non-AVX2) code paths. Neither changes a byte of the store.

Exit codes: 0 ok (skips are counted in the log, not fatal); 1 --dry-run found missing
scenes or skips; 2 bad usage or input, or --strict stopped at the first skip.";

/// Arguments of `geloc ingest`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct IngestArgs {
    /// List the adapters (name, metric, has_depth, description) and exit.
    #[arg(long, conflicts_with_all = ["dataset", "root", "out"])]
    list: bool,
    /// Adapter name (see --list).
    #[arg(long, required_unless_present = "list")]
    dataset: Option<String>,
    /// Dataset root in its raw release layout.
    #[arg(long, required_unless_present = "list")]
    root: Option<PathBuf>,
    /// View store directory to write (created; an interrupted run there is resumed).
    #[arg(long, required_unless_present_any = ["list", "dry_run"])]
    out: Option<PathBuf>,
    /// Only these scene ids (comma-separated or repeated); each must exist.
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<String>,
    /// Stop at the first skipped frame or scene (exit 2; nothing is committed).
    #[arg(long)]
    strict: bool,
    /// Read every selected scene and report views, skips and missing scenes; write nothing.
    #[arg(long)]
    dry_run: bool,
    /// Dataset manifest (split and selection rules, preprocessing, store options).
    #[arg(long)]
    manifest: Option<PathBuf>,
    /// Worker threads (0 = all cores); the output does not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Scenes read but not yet written, at most (bounds memory; 0 = 2 x threads).
    #[arg(long, default_value_t = 0)]
    scenes_in_flight: usize,
    /// Target shard size in MiB (overrides the manifest's [store] shard_mb).
    #[arg(long)]
    shard_mb: Option<u64>,
    /// Ingest only partition i of N (by scene; see docs/SCALE.md).
    #[arg(long, default_value = "0/1", value_parser = super::partition::parse,
          long_help = super::partition::HELP)]
    partition: geloc_core::Partition,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Print the dry-run report or the ingest summary as JSON.
    #[arg(long)]
    json: bool,
}

/// Run `geloc ingest`.
pub fn run(args: IngestArgs) -> anyhow::Result<ExitCode> {
    // Fewer page faults for the MB-sized buffers that pass between threads (module docs).
    geloc_ingest::alloc::tune_allocator();
    let registry = Registry::builtin();
    if args.list {
        println!("{:<16} {:<6} {:<9} description", "name", "metric", "has_depth");
        for a in registry.iter() {
            println!("{:<16} {:<6} {:<9} {}", a.name(), a.metric(), a.has_depth(), a.description());
        }
        return Ok(ExitCode::SUCCESS);
    }
    let (Some(dataset), Some(root)) = (args.dataset.as_deref(), args.root.clone()) else {
        anyhow::bail!("--dataset and --root are required (see --help)");
    };
    let adapter = registry.get(dataset).with_context(|| {
        format!("unknown dataset {dataset:?}; adapters: {}", registry.names().join(", "))
    })?;
    let out = args.out.clone().unwrap_or_default();
    let mut opts = IngestOptions::new(root, out.clone());
    opts.scenes = (!args.scenes.is_empty()).then(|| args.scenes.clone());
    opts.strict = args.strict;
    opts.manifest = args.manifest.clone();
    opts.threads = args.threads;
    opts.scenes_in_flight = args.scenes_in_flight;
    opts.progress = !args.quiet && !args.json;
    opts.partition = args.partition;
    if let Some(mb) = args.shard_mb {
        anyhow::ensure!(mb >= 1, "--shard-mb must be at least 1");
        let base = match &args.manifest {
            Some(m) => DatasetManifest::load(m)?.manifest.store_options(),
            None => StoreOptions::default(),
        };
        opts.store = Some(StoreOptions { target_shard_bytes: mb << 20, ..base });
    }
    notes(dataset, &args);
    if args.dry_run {
        let rep = dry_run(adapter, &opts)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&rep)?);
        } else {
            for s in &rep.scenes {
                let split = s.split.as_deref().map(|x| format!(" [{x}]")).unwrap_or_default();
                println!("scene {}{split}: {} views, {} skips", s.scene, s.views, s.skips.len());
                for k in &s.skips {
                    let frame = k.frame_id.as_deref().unwrap_or("-");
                    println!("  SKIP {} frame {frame} {}: {}", k.reason, k.file, k.detail);
                }
            }
            for m in &rep.missing_scenes {
                println!("MISSING scene {m}");
            }
            println!(
                "{}: {} of {} listed scenes selected, {} views would be written, {} skips, \
                 {} requested scenes missing",
                rep.dataset,
                rep.scenes.len(),
                rep.scenes_listed,
                rep.views,
                rep.skips,
                rep.missing_scenes.len()
            );
        }
        let clean = rep.missing_scenes.is_empty() && rep.skips == 0;
        return Ok(if clean { ExitCode::SUCCESS } else { ExitCode::from(EXIT_CHECK_FAILED) });
    }
    match ingest(adapter, &opts) {
        Ok(rep) => {
            let m = &rep.meta;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&rep.log)?);
            } else {
                println!(
                    "{}: {} views in {} scenes written to {} (skipped {} frames, {} scenes; \
                     resumed {} scenes; log {})",
                    m.dataset,
                    m.views,
                    m.scenes.len(),
                    out.display(),
                    m.skipped.frames,
                    m.skipped.scenes,
                    rep.resumed_scenes,
                    out.join(geloc_ingest::ingest_log::INGEST_LOG_NAME).display()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e @ IngestError::Strict { .. }) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(EXIT_BAD_INPUT))
        }
        Err(e) => Err(e.into()),
    }
}

fn notes(dataset: &str, args: &IngestArgs) {
    match &args.manifest {
        None => {
            let default = PathBuf::from("manifests").join(format!("{dataset}.toml"));
            if default.is_file() {
                eprintln!("note: {} exists; pass --manifest to apply it", default.display());
            }
        }
        Some(m) => {
            if let Ok(l) = DatasetManifest::load(m) {
                if !l.manifest.uninterpreted.is_empty() {
                    eprintln!(
                        "note: {}: recorded, not acted on by geloc: {}",
                        m.display(),
                        l.manifest.uninterpreted.join(", ")
                    );
                }
            }
        }
    }
}
