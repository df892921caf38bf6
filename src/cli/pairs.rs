//! `geloc pairs`: mine covisible pairs from a view store, or import a DUSt3R-family pair file
//! and resolve it against a view store; both write parquet pair tables
//! (crates/pairs `table` schema).

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use geloc_core::Partition;
use geloc_ingest::store::SceneEntry;
use geloc_ingest::Limits;
use geloc_pairs::import::{
    read_pair_file, resolve_pairs, MapResolver, PairFileKind, ResolvedView, UpstreamRef,
};
use geloc_pairs::mine::{mine_scene, MineConfig};
use geloc_pairs::plan::canonical_dataset;
use geloc_pairs::table::{rows_from_mined, sort_rows, write_table, TableWriter};
use geloc_pairs::views::{view_bucket_mask, InMemoryScene, MemoryView, ViewMeta};
use geloc_train::store_source::StreamingStore;

use super::EXIT_BAD_INPUT;

const AFTER_HELP: &str = "\
Examples:
  geloc pairs mine --store out/store --out out/pairs
  geloc pairs import --store out/store --from scannetpp_pairs/036bce3393/selected_pairs.npz \\
      --kind selected-pairs --scene 036bce3393 --out out/pairs
  geloc pairs mine --store stores/part-3/megadepth --out pairs/part-3 --partition 3/8
  geloc merge pairs --out pairs pairs/part-*

mine: covisibility in both directions (stride-8 points, depth test), default band [0.1, 0.9],
pruned candidates; --rule co3d / habitat reproduce DUSt3R's frame-gap / view-0 pairings.
import: an upstream reference (scene, name) resolves to the store view of that scene whose
frame id is the name, or the name without its extension(s).
Output: DIR/<dataset>.parquet (mine) or DIR/<dataset>-imported.parquet (import), named after
the store's dataset. --partition i/N keeps the scenes with xxh3(\"<dataset>/<scene>\") % N == i
(of a partition store or of the whole store) and writes DIR/partition.json; `geloc merge pairs`
combines the N directories into the single-run tables, byte for byte (docs/SCALE.md).
Exit codes: 0 ok, 2 bad usage or bad input.";

/// Arguments of `geloc pairs`.
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct PairsArgs {
    #[command(subcommand)]
    command: PairsCommand,
}

#[derive(Debug, Subcommand)]
enum PairsCommand {
    /// Mine covisible pairs scene by scene.
    Mine(MineArgs),
    /// Import a DUSt3R-family pair file.
    Import(ImportArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Rule {
    /// Covisibility band [0.1, 0.9], pruned candidates.
    Covisibility,
    /// CO3D / WildRGB-D frame gaps 5..30 step 5, all kept.
    Co3d,
    /// Habitat: view 0 of each 5-view batch with views 1..4.
    Habitat,
}

#[derive(Debug, Args)]
struct MineArgs {
    /// View store directory.
    #[arg(long)]
    store: PathBuf,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Pairing rule.
    #[arg(long, value_enum, default_value_t = Rule::Covisibility)]
    rule: Rule,
    /// Mine only partition i of N (by scene; see docs/SCALE.md).
    #[arg(long, default_value = "0/1", value_parser = super::partition::parse,
          long_help = super::partition::HELP)]
    partition: Partition,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Kind {
    SelectedPairs,
    AllMetadata,
    Megadepth,
    Blendedmvs,
    Staticthings3d,
    Waymo,
    Realestate10k,
}

#[derive(Debug, Args)]
struct ImportArgs {
    /// View store directory.
    #[arg(long)]
    store: PathBuf,
    /// Upstream pair file.
    #[arg(long)]
    from: PathBuf,
    /// Layout of the pair file.
    #[arg(long, value_enum)]
    kind: Kind,
    /// Scene of a selected_pairs.npz file (default: its directory name).
    #[arg(long)]
    scene: Option<String>,
    /// Split written into the table.
    #[arg(long, default_value = "train")]
    split: String,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Keep only pairs of scenes of partition i of N (see docs/SCALE.md).
    #[arg(long, default_value = "0/1", value_parser = super::partition::parse,
          long_help = super::partition::HELP)]
    partition: Partition,
}

/// Run `geloc pairs`.
pub fn run(args: PairsArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        PairsCommand::Mine(a) => mine(a),
        PairsCommand::Import(a) => import(a),
    }
}

fn dataset_key(name: &str) -> String {
    canonical_dataset(name).map_or_else(|| name.to_string(), str::to_string)
}

fn mine(a: MineArgs) -> anyhow::Result<ExitCode> {
    // The streaming reader drops its shard mappings as it goes: resident memory does not
    // grow with the store (geloc_train::store_source).
    let store = match StreamingStore::open(&a.store) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: {e}", a.store.display());
            return Ok(ExitCode::from(EXIT_BAD_INPUT));
        }
    };
    let cfg = match a.rule {
        Rule::Covisibility => MineConfig::default(),
        Rule::Co3d => MineConfig::co3d_parity(),
        Rule::Habitat => MineConfig::habitat_parity(),
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    super::partition::write_marker(&a.out, "pairs", a.partition)?;
    // Named after the store's dataset (not its first view), so that every partition, even
    // one without scenes, writes the same file name.
    let store_dataset = store.meta().dataset.clone();
    let dataset = dataset_key(&store_dataset);
    let path =
        a.out.join(format!("{}.parquet", if dataset.is_empty() { "empty" } else { &dataset }));
    // Rows go out in table order (dataset, split, scene, ...): the store's scenes are sorted
    // by name, so mining split by split (splits sorted) and sorting each scene's rows gives
    // that order, and the writer streams row groups instead of holding every row.
    let split_of = |e: &SceneEntry| e.split.clone().unwrap_or_else(|| "train".to_string());
    let splits: BTreeSet<String> = store.scenes().iter().map(split_of).collect();
    let mut table = TableWriter::create(&path)?;
    let mine_split = |split: &str, table: &mut TableWriter| -> anyhow::Result<()> {
        for entry in store.scenes() {
            if split_of(entry) != split || !a.partition.contains(&store_dataset, &entry.name) {
                continue;
            }
            let mut mem = Vec::new();
            for v in store.scene_views(&entry.name).into_iter().flatten() {
                let v = v?;
                mem.push(MemoryView {
                    meta: ViewMeta {
                        id: v.key.clone(),
                        k: v.intrinsics,
                        world_from_cam: v.world_from_cam,
                        width: v.width as usize,
                        height: v.height as usize,
                    },
                    depth: v.depth,
                });
            }
            let scene =
                InMemoryScene { dataset: dataset.clone(), scene: entry.name.clone(), views: mem };
            let (pairs, st) = mine_scene(&scene, &cfg)?;
            eprintln!(
                "scene {}: {} views ({} without depth, not mined), {} candidates, {} scored, {} \
                 kept",
                entry.name, st.views, st.without_depth, st.candidates, st.scored, st.kept
            );
            let mut rows = rows_from_mined(&scene, split, &pairs)?;
            sort_rows(&mut rows);
            for r in rows {
                table.push(r)?;
            }
        }
        Ok(())
    };
    for split in &splits {
        if let Err(e) = mine_split(split, &mut table) {
            table.abort();
            return Err(e);
        }
    }
    let n = table.finish()?;
    println!("{n} pairs -> {}", path.display());
    Ok(ExitCode::SUCCESS)
}

fn import(a: ImportArgs) -> anyhow::Result<ExitCode> {
    let store = match StreamingStore::open(&a.store) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: {e}", a.store.display());
            return Ok(ExitCode::from(EXIT_BAD_INPUT));
        }
    };
    let kind = match a.kind {
        Kind::SelectedPairs => {
            let scene = a.scene.clone().or_else(|| {
                a.from
                    .parent()
                    .and_then(|p| p.file_name())
                    .map(|s| s.to_string_lossy().into_owned())
            });
            PairFileKind::SelectedPairs { scene: scene.unwrap_or_default() }
        }
        Kind::AllMetadata => PairFileKind::AllMetadata,
        Kind::Megadepth => PairFileKind::MegaDepth,
        Kind::Blendedmvs => PairFileKind::BlendedMvs,
        Kind::Staticthings3d => PairFileKind::StaticThings3D,
        Kind::Waymo => PairFileKind::Waymo,
        Kind::Realestate10k => PairFileKind::RealEstate10K,
    };
    let pairs = match read_pair_file(&a.from, &kind, &Limits::default()) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(EXIT_BAD_INPUT));
        }
    };
    // Resolver: (scene, frame id) and (scene, frame id of the name minus extensions).
    let mut map = MapResolver(BTreeMap::new());
    let store_dataset = store.meta().dataset.clone();
    let dataset = dataset_key(&store_dataset);
    for id in 0..store.len() {
        let v = store.view(id)?;
        let rv = ResolvedView {
            id: v.key.clone(),
            scene: v.scene.clone(),
            buckets: view_bucket_mask(v.width as usize, v.height as usize),
        };
        map.0.insert(UpstreamRef { scene: v.scene.clone(), name: v.frame_id.clone() }, rv);
    }
    let stripped: Vec<_> = pairs
        .into_iter()
        .map(|mut p| {
            for r in [&mut p.a, &mut p.b] {
                while !map.0.contains_key(r) {
                    match r.name.rsplit_once('.') {
                        Some((stem, _)) if !stem.is_empty() => r.name = stem.to_string(),
                        _ => break,
                    }
                }
            }
            p
        })
        .collect();
    // A partition keeps the pairs whose first view's scene is in it (both views of an
    // upstream pair are in one scene), before resolving, so that a partition store reports
    // no other partition's pairs as unresolved.
    let before = stripped.len();
    let stripped: Vec<_> =
        stripped.into_iter().filter(|p| a.partition.contains(&store_dataset, &p.a.scene)).collect();
    if !a.partition.is_all() {
        println!("partition {}: {} of {before} pairs", a.partition, stripped.len());
    }
    let (mut rows, rep) = resolve_pairs(&dataset, &a.split, &stripped, &map);
    rows.retain(|r| a.partition.contains(&store_dataset, &r.scene));
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    super::partition::write_marker(&a.out, "pairs", a.partition)?;
    let path = a
        .out
        .join(format!("{}-imported.parquet", if dataset.is_empty() { "empty" } else { &dataset }));
    write_table(&path, &mut rows)?;
    println!(
        "{} pairs in {}: {} resolved, {} unresolved ({} distinct views) -> {}",
        rep.total,
        a.from.display(),
        rep.resolved,
        rep.unresolved_pairs,
        rep.unresolved_refs.len(),
        path.display()
    );
    for r in rep.unresolved_refs.iter().take(20) {
        println!("  unresolved: scene {:?} name {:?}", r.scene, r.name);
    }
    if rep.unresolved_refs.len() > 20 {
        println!("  ... {} more", rep.unresolved_refs.len() - 20);
    }
    Ok(ExitCode::SUCCESS)
}
