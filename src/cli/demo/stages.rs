//! The stages of `geloc demo`, each a thin call into its crate's library API: synthesize a
//! dataset in its native layout (geloc-layouts), ingest it (geloc-ingest), mine its pairs
//! (geloc-pairs), plan an epoch over every pair table (geloc-pairs plan) and build training
//! shards from the plan (geloc-train). Every stage is deterministic for a given seed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use geloc_ingest::run::{ingest, IngestOptions};
use geloc_ingest::store::ViewStoreReader;
use geloc_ingest::Adapter;
use geloc_layouts::{Layout, LayoutSpec, WriteSummary};
use geloc_pairs::mine::{mine_scene, Candidates, MineConfig};
use geloc_pairs::plan::{bucket_bit, Catalog, EpochPlan, MixNode, Mixture};
use geloc_pairs::table::{rows_from_mined, write_table, PairRow};
use geloc_pairs::views::{InMemoryScene, MemoryView, ViewMeta};
use geloc_train::store_source::StoreViews;
use geloc_train::{build, BuildOptions, BuildSummary, PairEntry, PairSource, TrainError};

/// Split assigned to scenes whose store entry has none (no manifest applied).
pub const DEFAULT_SPLIT: &str = "train";

/// Stage 1: write `spec` in the dataset's native layout under `raw`.
pub fn synthesize(
    layout: &dyn Layout,
    spec: &LayoutSpec,
    raw: &Path,
) -> anyhow::Result<WriteSummary> {
    layout.write(spec, raw).with_context(|| format!("{}: writing the native layout", layout.name()))
}

/// What ingest wrote for one dataset.
#[derive(Debug, Clone)]
pub struct Ingested {
    /// Views written to the store.
    pub views: u64,
    /// Frames skipped (counted in the ingest log).
    pub skipped_frames: u64,
    /// Scenes skipped whole.
    pub skipped_scenes: u64,
}

/// Stage 2: ingest `raw` with `adapter` into the view store `store`.
pub fn ingest_dataset(
    adapter: &dyn Adapter,
    raw: &Path,
    store: &Path,
    threads: usize,
) -> anyhow::Result<Ingested> {
    let mut opts = IngestOptions::new(raw, store);
    opts.threads = threads;
    let rep = ingest(adapter, &opts).with_context(|| format!("{}: ingest", adapter.name()))?;
    Ok(Ingested {
        views: rep.meta.views,
        skipped_frames: rep.meta.skipped.frames,
        skipped_scenes: rep.meta.skipped.scenes,
    })
}

/// The mining rule of a dataset: DUSt3R's parity rules where DUSt3R has one (CO3D and
/// WildRGB-D frame gaps, Habitat view groups; the frame-gap rule for datasets without depth),
/// covisibility mining otherwise.
pub fn mine_config(dataset: &str, has_depth: bool) -> MineConfig {
    match dataset {
        "co3d" | "wildrgbd" => MineConfig::co3d_parity(),
        "habitat" => MineConfig::habitat_parity(),
        _ if !has_depth => MineConfig::co3d_parity(),
        _ => MineConfig::default(),
    }
}

/// Load one scene of a view store into memory (ids are frame ids, sorted by the miner).
fn load_scene(
    reader: &ViewStoreReader,
    dataset: &str,
    scene: &str,
) -> anyhow::Result<InMemoryScene> {
    let it = reader
        .scene_views(scene)
        .with_context(|| format!("{dataset}: scene {scene} listed but not in the store"))?;
    let mut views = Vec::new();
    for v in it {
        let v = v.with_context(|| format!("{dataset}/{scene}: reading a view"))?;
        views.push(MemoryView {
            meta: ViewMeta {
                id: v.frame_id,
                k: v.intrinsics,
                world_from_cam: v.world_from_cam,
                width: v.width as usize,
                height: v.height as usize,
            },
            depth: v.depth,
        });
    }
    Ok(InMemoryScene { dataset: dataset.to_owned(), scene: scene.to_owned(), views })
}

/// Stage 3: mine every scene of the store `store` and write the pair table `table`.
/// Returns the table rows (sorted, as written).
pub fn mine_dataset(dataset: &str, store: &Path, table: &Path) -> anyhow::Result<Vec<PairRow>> {
    let reader = ViewStoreReader::open(store)
        .with_context(|| format!("{dataset}: opening the view store {}", store.display()))?;
    let cfg = mine_config(dataset, reader.meta().has_depth);
    let mut rows = Vec::new();
    for entry in reader.scenes() {
        let mut scene = load_scene(&reader, dataset, &entry.name)?;
        if matches!(cfg.candidates, Candidates::All | Candidates::Pruned { .. }) {
            // Covisibility needs depth: views without it (e.g. MegaDepth frames whose depth
            // map is missing) take part in no mined pair.
            scene.views.retain(|v| v.depth.is_some());
        }
        let (pairs, _stats) = mine_scene(&scene, &cfg)
            .with_context(|| format!("{dataset}/{}: mining", entry.name))?;
        let split = entry.split.as_deref().unwrap_or(DEFAULT_SPLIT);
        rows.extend(rows_from_mined(&scene, split, &pairs)?);
    }
    if let Some(dir) = table.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    write_table(table, &mut rows).with_context(|| format!("writing {}", table.display()))?;
    Ok(rows)
}

/// The mixture with every `n @ source` draw set to `pairs` and the sources that have no
/// usable pairs in `catalog` removed (`None` when nothing is left).
pub fn scale_mixture(
    node: &MixNode,
    pairs: u64,
    catalog: &Catalog,
    plan_mask: u8,
) -> Option<MixNode> {
    let usable = |n: &MixNode| {
        n.sources().iter().all(|s| {
            catalog
                .get(&(s.dataset.clone(), s.split.clone()))
                .is_some_and(|p| p.masks.iter().any(|&m| m & plan_mask != 0))
        })
    };
    match node {
        MixNode::Source(_) => usable(node).then(|| node.clone()),
        MixNode::Resized { inner, .. } => scale_mixture(inner, pairs, catalog, plan_mask)
            .map(|inner| MixNode::Resized { n: pairs, inner: Box::new(inner) }),
        MixNode::Repeat { k, inner } => scale_mixture(inner, pairs, catalog, plan_mask)
            .map(|inner| MixNode::Repeat { k: *k, inner: Box::new(inner) }),
        MixNode::Cat(items) => {
            let kept: Vec<MixNode> =
                items.iter().filter_map(|c| scale_mixture(c, pairs, catalog, plan_mask)).collect();
            (!kept.is_empty()).then_some(MixNode::Cat(kept))
        }
    }
}

/// The plan mask (see [`bucket_bit`]) of a mixture's buckets.
pub fn plan_mask(m: &Mixture) -> u8 {
    m.buckets.iter().fold(0u8, |acc, &b| acc | bucket_bit(b))
}

/// One pair drawn by the plan, resolved to its table row.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Drawn {
    /// Dataset key.
    pub dataset: String,
    /// Scene.
    pub scene: String,
    /// View a (frame id).
    pub view_a: String,
    /// View b (frame id).
    pub view_b: String,
}

/// Stage 4 output: the epoch's draws.
#[derive(Debug, Clone)]
pub struct Planned {
    /// Plan hash.
    pub hash: u64,
    /// Steps in the epoch.
    pub steps: u64,
    /// Draws per dataset (positions of the epoch).
    pub draws: BTreeMap<String, u64>,
    /// Every distinct drawn pair with the bucket short sides it is drawn at.
    pub pairs: BTreeMap<Drawn, Vec<usize>>,
    /// The plan as JSON (one entry per step).
    pub json: serde_json::Value,
}

/// Stage 4: the epoch plan of `mixture` over `rows` (sorted table rows of every dataset).
pub fn plan_epoch(
    mixture: &Mixture,
    catalog: &Catalog,
    groups: &BTreeMap<(String, String), Vec<PairRow>>,
    epoch: u64,
    batch: u64,
) -> anyhow::Result<Planned> {
    let plan = EpochPlan::new(mixture, catalog, epoch, batch).context("planning the epoch")?;
    let sources = plan.sources();
    let mut draws: BTreeMap<String, u64> = BTreeMap::new();
    let mut pairs: BTreeMap<Drawn, Vec<usize>> = BTreeMap::new();
    let mut steps_json = Vec::new();
    for step in 0..plan.steps() {
        let b = plan.batch(step).with_context(|| format!("plan step {step}"))?;
        let short = b.bucket.short_side();
        let mut items = Vec::with_capacity(b.items.len());
        for it in &b.items {
            let &(d, sp) = sources.get(it.source).context("plan item names no source")?;
            let row = usize::try_from(it.pair)
                .ok()
                .and_then(|i| groups.get(&(d.to_owned(), sp.to_owned()))?.get(i))
                .with_context(|| {
                    format!("plan item {d}/{sp} pair {} not in the tables", it.pair)
                })?;
            *draws.entry(d.to_owned()).or_default() += 1;
            let drawn = Drawn {
                dataset: row.dataset.clone(),
                scene: row.scene.clone(),
                view_a: row.view_a.clone(),
                view_b: row.view_b.clone(),
            };
            let sides = pairs.entry(drawn).or_default();
            if !sides.contains(&short) {
                sides.push(short);
                sides.sort_unstable_by(|a, b| b.cmp(a));
            }
            items.push(serde_json::json!([d, row.scene, row.view_a, row.view_b]));
        }
        steps_json.push(serde_json::json!({
            "step": step, "bucket": b.bucket.to_string(), "substituted": b.substituted,
            "pairs": items,
        }));
    }
    let json = serde_json::json!({
        "mixture": mixture.name, "canonical": mixture.canonical(),
        "plan_hash": format!("{:016x}", plan.hash()), "epoch": epoch, "global_batch": batch,
        "steps": steps_json, "sources": plan.summary(),
    });
    Ok(Planned { hash: plan.hash(), steps: plan.steps(), draws, pairs, json })
}

/// The drawn pairs of one dataset as the builder's [`PairSource`].
pub struct DrawnPairs(pub Vec<PairEntry>);

impl PairSource for DrawnPairs {
    fn pairs(&self) -> Result<Vec<PairEntry>, TrainError> {
        Ok(self.0.clone())
    }
}

/// Stage 5: build the training shards of `dataset`'s drawn pairs from its view store.
pub fn build_dataset(
    dataset: &str,
    store: &Path,
    drawn: &BTreeMap<Drawn, Vec<usize>>,
    out: &Path,
) -> anyhow::Result<BuildSummary> {
    let key = |scene: &str, frame: &str| geloc_ingest::store::view_key(dataset, scene, frame);
    let entries: Vec<PairEntry> = drawn
        .iter()
        .filter(|(d, _)| d.dataset == dataset)
        .map(|(d, sides)| PairEntry {
            a: key(&d.scene, &d.view_a),
            b: key(&d.scene, &d.view_b),
            short_sides: sides.clone(),
        })
        .collect();
    let views = StoreViews::open(&[store])
        .with_context(|| format!("{dataset}: opening {}", store.display()))?;
    build(&views, &DrawnPairs(entries), out, &BuildOptions::default())
        .with_context(|| format!("{dataset}: building training shards in {}", out.display()))
}

/// `dir/<name>` for each stage directory of the demo.
pub fn stage_dir(out: &Path, stage: &str, dataset: &str) -> PathBuf {
    out.join(stage).join(dataset)
}
