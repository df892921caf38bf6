//! The ingest driver: adapter -> view store (`geloc ingest`).
//!
//! [`ingest`] lists the scenes (sorted), applies `--scenes` and the manifest's selection,
//! reads scenes in parallel on a rayon pool with a bounded number in flight (their frames in
//! parallel too), and writes them in scene order (byte-identical for any thread count) with
//! a progress bar on stderr; the oldest scene's views are written while it is being read.
//! Every skipped frame or scene goes to the ingest log. After a crash, rerunning the same
//! command resumes: completed shards are kept (the shard set's resume rules), finished
//! scenes come from the journal ([`journal`]), and only the rest is read again; the result
//! is byte-identical to an uninterrupted run. `strict` stops at the first skip (in store
//! order) without committing. [`dry_run`] reads every selected scene and reports what would
//! be written and what is missing, writing nothing.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::adapter::{Adapter, AdapterError, SceneItem, SceneRef, Sink, Staged};
use crate::ingest_log::{IngestLog, SkipEntry, SkipKind, INGEST_LOG_NAME};
use crate::limits::Limits;
use crate::manifest::{DatasetManifest, LoadedManifest, ManifestError};
use crate::store::writer::{config_hash, encode_view_owned, relative_source, write_atomic};
use crate::store::{
    xxh3_hex, EncodedView, SkipTotals, StoreError, StoreMeta, StoreOptions, ViewStoreWriter,
    SHARD_PREFIX, STORE_FORMAT, VIEW_SCHEMA_NAME,
};

pub mod journal;
pub mod merge;
mod pipeline;
mod resume;

use journal::{Journal, JournalScene, JOURNAL_NAME};
use pipeline::Event;

/// Options of one ingest run.
#[derive(Debug, Clone)]
pub struct IngestOptions {
    /// Dataset root (raw layout).
    pub root: PathBuf,
    /// Store directory.
    pub out: PathBuf,
    /// Only these scene ids (all must exist).
    pub scenes: Option<Vec<String>>,
    /// Stop at the first skipped frame or scene.
    pub strict: bool,
    /// Manifest file (`manifests/<name>.toml`).
    pub manifest: Option<PathBuf>,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Scenes read but not yet written at most (0 = 2 x threads).
    pub scenes_in_flight: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// fsync shards, metadata and journal (turn off only in tests).
    pub fsync: bool,
    /// Parser limits handed to the adapter.
    pub limits: Limits,
    /// Store options overriding the manifest's `[store]`.
    pub store: Option<StoreOptions>,
    /// Only the scenes of this partition (`xxh3("<dataset>/<scene>") % N == i`, see
    /// [`geloc_core::partition`]); the default 0/1 takes every scene. The partition is part
    /// of the configuration (`config.partition`, absent for 0/1); [`merge`] combines the
    /// stores of all partitions into the store a single run writes.
    pub partition: geloc_core::Partition,
}

impl IngestOptions {
    /// Defaults for `root` and `out`.
    pub fn new(root: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        IngestOptions {
            root: root.into(),
            out: out.into(),
            scenes: None,
            strict: false,
            manifest: None,
            threads: 0,
            scenes_in_flight: 0,
            progress: false,
            fsync: true,
            limits: Limits::default(),
            store: None,
            partition: geloc_core::Partition::ALL,
        }
    }
}

/// Errors of an ingest run.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// Listing the scenes failed (e.g. the root is not this dataset's layout).
    #[error(transparent)]
    Adapter(#[from] AdapterError),
    /// The manifest is unreadable or does not fit.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// Writing the store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// `--scenes` named scenes the adapter does not list.
    #[error("{dataset}: unknown scene(s) under {}: {}", root.display(), names.join(", "))]
    UnknownScenes {
        /// Adapter name.
        dataset: String,
        /// Dataset root.
        root: PathBuf,
        /// The missing names.
        names: Vec<String>,
    },
    /// The manifest is for another dataset.
    #[error("{}: manifest is for dataset {found:?}, not {expected:?}", path.display())]
    ManifestDataset {
        /// Manifest path.
        path: PathBuf,
        /// Its `name`.
        found: String,
        /// The adapter.
        expected: String,
    },
    /// The manifest states a dataset flag that the adapter contradicts.
    #[error("{}: manifest says {key} = {}, the adapter says {actual}", path.display(), !actual)]
    ManifestFlag {
        /// Manifest path.
        path: PathBuf,
        /// `metric` or `has_depth`.
        key: &'static str,
        /// The adapter's value.
        actual: bool,
    },
    /// `strict` stopped the run at this skip (nothing committed; log written).
    #[error("--strict: stopped at the first skip: scene {:?} frame {:?}: {} ({}): {}",
        entry.scene, entry.frame_id, entry.reason, entry.file, entry.detail)]
    Strict {
        /// The skip.
        entry: Box<SkipEntry>,
    },
    /// The rayon pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
    /// Partition stores cannot be merged (missing or duplicate partitions, different
    /// configurations, an incomplete store).
    #[error("{}: cannot merge: {detail}", path.display())]
    Merge {
        /// The partition store (or output directory) at fault.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

/// The result of a finished run.
#[derive(Debug, Clone)]
pub struct IngestReport {
    /// `store.json` as written.
    pub meta: StoreMeta,
    /// The ingest log as written.
    pub log: IngestLog,
    /// Scenes taken from an earlier, interrupted run.
    pub resumed_scenes: u64,
    /// Records kept from an earlier run.
    pub resumed_records: u64,
}

/// What a dry run found for one scene.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DryScene {
    /// Scene id.
    pub scene: String,
    /// Split from the manifest.
    pub split: Option<String>,
    /// Views that would be written.
    pub views: u64,
    /// What would be skipped (missing files, bad frames, a bad scene).
    pub skips: Vec<SkipEntry>,
}

/// The result of [`dry_run`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DryRunReport {
    /// Adapter name.
    pub dataset: String,
    /// Scenes listed by the adapter.
    pub scenes_listed: u64,
    /// `--scenes` names the adapter does not list.
    pub missing_scenes: Vec<String>,
    /// Selected scenes in store order.
    pub scenes: Vec<DryScene>,
    /// Total views that would be written.
    pub views: u64,
    /// Total skips.
    pub skips: u64,
}

/// Everything decided before reading: scenes, manifest, options, configuration hash.
struct Plan {
    listed: u64,
    selected: Vec<(SceneRef, Option<String>)>,
    missing: Vec<String>,
    manifest: Option<LoadedManifest>,
    store: StoreOptions,
    params: serde_json::Value,
    config: serde_json::Value,
    config_xxh3: String,
}

fn plan(adapter: &dyn Adapter, opts: &IngestOptions) -> Result<Plan, IngestError> {
    let manifest = opts.manifest.as_deref().map(DatasetManifest::load).transpose()?;
    if let Some(m) = &manifest {
        if m.manifest.name != adapter.name() {
            return Err(IngestError::ManifestDataset {
                path: m.path.clone(),
                found: m.manifest.name.clone(),
                expected: adapter.name().to_owned(),
            });
        }
        let flags = [
            ("metric", m.manifest.metric, adapter.metric()),
            ("has_depth", m.manifest.has_depth, adapter.has_depth()),
        ];
        for (key, stated, actual) in flags {
            if stated.is_some_and(|s| s != actual) {
                return Err(IngestError::ManifestFlag { path: m.path.clone(), key, actual });
            }
        }
    }
    let mut listed = adapter.list_scenes(&opts.root, &opts.limits)?;
    listed.sort();
    listed.dedup_by(|a, b| a.name == b.name);
    let n_listed = listed.len() as u64;
    let mut missing = Vec::new();
    if let Some(want) = &opts.scenes {
        let mut want = want.clone();
        want.sort();
        want.dedup();
        for w in &want {
            if listed.binary_search_by(|s| s.name.as_str().cmp(w)).is_err() {
                missing.push(w.clone());
            }
        }
        listed.retain(|s| want.binary_search(&s.name).is_ok());
    }
    let m = manifest.as_ref().map(|m| &m.manifest);
    let selected: Vec<(SceneRef, Option<String>)> = listed
        .into_iter()
        .filter(|s| m.is_none_or(|m| m.selects(&s.name)))
        .map(|s| {
            let split = m.map(|m| m.split_of(&s.name));
            (s, split)
        })
        .collect();
    let store = opts.store.or_else(|| m.map(DatasetManifest::store_options)).unwrap_or_default();
    let params = m.map_or_else(|| serde_json::json!({}), DatasetManifest::preprocessing_json);
    // The configuration names the whole selection; a partition adds `partition` and keeps
    // only its scenes, so that merging all partitions gives a single run's configuration.
    let names: Vec<&str> = selected.iter().map(|(s, _)| s.name.as_str()).collect();
    let mut config = serde_json::json!({
        "schema": VIEW_SCHEMA_NAME,
        "dataset": adapter.name(),
        "scene_count": names.len(),
        "scenes_xxh3": xxh3_hex(names.join("\n").as_bytes()),
        "manifest_config_xxh3": manifest.as_ref().map(|m| m.info.config_xxh3.clone()),
        "store": store,
        "preprocessing": params,
    });
    let part = opts.partition;
    let mut selected = selected;
    if !part.is_all() {
        if let Some(obj) = config.as_object_mut() {
            let p = serde_json::json!({"index": part.index(), "count": part.count()});
            obj.insert(merge::PARTITION_KEY.to_owned(), p);
        }
        selected.retain(|(s, _)| part.contains(adapter.name(), &s.name));
    }
    let config_xxh3 = config_hash(&config);
    Ok(Plan { listed: n_listed, selected, missing, manifest, store, params, config, config_xxh3 })
}

/// One scene read (and, unless dry, encoded): what is left once its views have been
/// streamed.
struct SceneResult {
    /// Views delivered (encoded and emitted, or counted in a dry run).
    counted: u64,
    skips: Vec<SkipEntry>,
}

/// Encoded views emitted per part while a scene is read ([`pipeline::ordered_streaming`]).
const PART_VIEWS: usize = 8;

/// Reads one scene; its encoded views go to `emit` in parts of [`PART_VIEWS`], in frame-id
/// order. A view whose frame id is not above the previous one is skipped
/// (`duplicate_frame_id`, or `frame_out_of_order`, which no built-in adapter delivers). A
/// scene error ends the scene: the views emitted before it stay, nothing after it is read.
fn read_one(
    adapter: &dyn Adapter,
    scene: &SceneRef,
    opts: &IngestOptions,
    plan: &Plan,
    encode: bool,
    emit: &mut dyn FnMut(Vec<EncodedView>),
) -> SceneResult {
    let root = opts.root.as_path();
    let mut part: Vec<EncodedView> = Vec::new();
    let mut counted = 0u64;
    let mut skips: Vec<SkipEntry> = Vec::new();
    let mut last: Option<String> = None;
    let frame_skip = |frame: &str, reason: &str, file: &Path, detail: String| SkipEntry {
        scene: scene.name.clone(),
        frame_id: Some(frame.to_owned()),
        kind: SkipKind::Frame,
        reason: reason.to_owned(),
        file: relative_source(file, root),
        detail,
    };
    let strict = opts.strict;
    // The per-item stage, run in parallel inside the adapter's `send_parallel`; a panic
    // there is this frame's skip, so what a scene delivers never depends on batching.
    let prepare = |item: SceneItem| -> Staged {
        let id = match &item {
            SceneItem::View(v) => (v.frame_id.clone(), v.source.clone()),
            SceneItem::Skipped(s) => (s.frame_id.clone().unwrap_or_default(), s.path.clone()),
        };
        let staged = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match item {
            SceneItem::Skipped(s) => Staged::Skip(Box::new(SkipEntry::from_skip(&s, root))),
            SceneItem::View(v) if v.scene != scene.name || v.dataset != adapter.name() => {
                let d = format!("view of {}/{} delivered for this scene", v.dataset, v.scene);
                Staged::Skip(Box::new(frame_skip(&v.frame_id, "wrong_scene", &v.source, d)))
            }
            SceneItem::View(v) if !encode => {
                drop(v);
                Staged::Counted(id.0.clone())
            }
            SceneItem::View(v) => match encode_view_owned(v, root, plan.store.rgb, &plan.params) {
                Ok(e) => Staged::View(Box::new(e)),
                Err((e, v)) => {
                    Staged::Skip(Box::new(frame_skip(&v.frame_id, e.reason, &v.source, e.detail)))
                }
            },
        }));
        staged.unwrap_or_else(|_| {
            let d = "encoding this view panicked".to_owned();
            Staged::Skip(Box::new(frame_skip(&id.0, "frame_encode_panic", &id.1, d)))
        })
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut accept = |item: Staged| {
            let frame = match &item {
                Staged::Skip(_) => None,
                Staged::Counted(f) => Some(f.clone()),
                Staged::View(e) => Some(e.frame_id.clone()),
            };
            let order = match (&frame, &last) {
                (Some(f), Some(l)) if f == l => Some(("duplicate_frame_id", "a second view")),
                (Some(f), Some(l)) if f < l => Some(("frame_out_of_order", "a view")),
                _ => None,
            };
            match (item, order) {
                (Staged::Skip(s), _) => skips.push(*s),
                (_, Some((reason, what))) => {
                    let f = frame.unwrap_or_default();
                    let d = format!("{what} with this frame id after {:?}", last.as_deref());
                    skips.push(SkipEntry {
                        scene: scene.name.clone(),
                        frame_id: Some(f),
                        kind: SkipKind::Frame,
                        reason: reason.into(),
                        file: String::new(),
                        detail: d,
                    });
                }
                (Staged::Counted(_), None) => {
                    counted += 1;
                    last = frame;
                }
                (Staged::View(e), None) => {
                    counted += 1;
                    last = frame;
                    part.push(*e);
                    if part.len() >= PART_VIEWS {
                        emit(std::mem::take(&mut part));
                    }
                }
            }
            if strict && !skips.is_empty() {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let mut sink = Sink::staged(&prepare, &mut accept);
        adapter.read_scene(scene, &opts.limits, &mut sink)
    }));
    if !part.is_empty() {
        emit(part);
    }
    let scene_error = match result {
        Ok(Ok(())) => None,
        Ok(Err(e)) => Some(SkipEntry::from_scene_error(&scene.name, &e, root)),
        Err(_) => Some(SkipEntry {
            scene: scene.name.clone(),
            frame_id: None,
            kind: SkipKind::Scene,
            reason: "scene_adapter_panic".into(),
            file: String::new(),
            detail: "the adapter panicked while reading this scene".into(),
        }),
    };
    skips.extend(scene_error);
    skips.sort();
    SceneResult { counted, skips }
}

fn pool(opts: &IngestOptions) -> Result<(rayon::ThreadPool, usize), IngestError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
        .map_err(|e| IngestError::Pool(e.to_string()))?;
    let threads = pool.current_num_threads().max(1);
    let window = if opts.scenes_in_flight == 0 { 2 * threads } else { opts.scenes_in_flight };
    Ok((pool, window))
}

fn progress_bar(show: bool, n: u64) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar =
        indicatif::ProgressBar::with_draw_target(Some(n), indicatif::ProgressDrawTarget::stderr());
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} scenes, {msg} ({eta})",
    ) {
        bar.set_style(style);
    }
    bar
}

/// Read every selected scene and report views and skips, writing nothing.
pub fn dry_run(adapter: &dyn Adapter, opts: &IngestOptions) -> Result<DryRunReport, IngestError> {
    let plan = plan(adapter, opts)?;
    let (pool, window) = pool(opts)?;
    let bar = progress_bar(opts.progress, plan.selected.len() as u64);
    let mut scenes = Vec::with_capacity(plan.selected.len());
    let work = |i: usize| {
        plan.selected.get(i).map(|(s, _)| read_one(adapter, s, opts, &plan, false, &mut |_| {}))
    };
    let mut consume = |i: usize, r: Option<SceneResult>| -> Result<bool, IngestError> {
        if let (Some(r), Some((s, split))) = (r, plan.selected.get(i)) {
            scenes.push(DryScene {
                scene: s.name.clone(),
                split: split.clone(),
                views: r.counted,
                skips: r.skips,
            });
        }
        bar.inc(1);
        Ok(true)
    };
    pipeline::ordered_parallel(&pool, plan.selected.len(), window, &work, &mut consume)?;
    bar.finish_and_clear();
    let views = scenes.iter().map(|s| s.views).sum();
    let skips = scenes.iter().map(|s| s.skips.len() as u64).sum();
    Ok(DryRunReport {
        dataset: adapter.name().to_owned(),
        scenes_listed: plan.listed,
        missing_scenes: plan.missing,
        scenes,
        views,
        skips,
    })
}

/// Ingest the selected scenes of `adapter` under `opts.root` into the store `opts.out`.
pub fn ingest(adapter: &dyn Adapter, opts: &IngestOptions) -> Result<IngestReport, IngestError> {
    let plan = plan(adapter, opts)?;
    if !plan.missing.is_empty() {
        return Err(IngestError::UnknownScenes {
            dataset: adapter.name().to_owned(),
            root: opts.root.clone(),
            names: plan.missing,
        });
    }
    let out = opts.out.as_path();
    let journal_path = out.join(JOURNAL_NAME);
    let earlier = journal::read_journal(&journal_path)?;
    resume::check_foreign(out, earlier.as_ref().map(|(h, _)| h.as_str()), &plan.config_xxh3)?;
    let mut writer = ViewStoreWriter::create(out, &plan.store, opts.fsync)?;
    let rp = writer.resume()?;
    let names: Vec<&str> = plan.selected.iter().map(|(s, _)| s.name.as_str()).collect();
    let done = resume::reconcile(out, &names, earlier.map(|(_, s)| s).unwrap_or_default(), &rp)?;
    let mut journal = Journal::create(&journal_path, &plan.config_xxh3, &done.scenes, opts.fsync)?;

    let dataset = adapter.name();
    let mut log = IngestLog::new(dataset, plan.listed, plan.selected.len() as u64);
    for (s, (_, split)) in done.scenes.iter().zip(&plan.selected) {
        log.add_scene(dataset, &s.scene, split.clone(), s.views, &s.skips);
    }
    if opts.strict {
        // Scenes finished by an earlier (non-strict) run count too.
        if let Some(first) = done.scenes.iter().flat_map(|s| s.skips.first()).next() {
            log.sort();
            log.stopped_at = Some(first.clone());
            write_atomic(&out.join(INGEST_LOG_NAME), &log.to_json(), opts.fsync)?;
            return Err(IngestError::Strict { entry: Box::new(first.clone()) });
        }
    }
    let start = done.scenes.len();
    let todo = &plan.selected[start..];
    let (pool, window) = pool(opts)?;
    let bar = progress_bar(opts.progress, plan.selected.len() as u64);
    bar.set_position(start as u64);
    let mut drop_first = done.partial_views;
    let mut stopped: Option<SkipEntry> = None;
    let work = |i: usize, emit: &mut dyn FnMut(Vec<EncodedView>)| {
        todo.get(i).map(|(s, _)| read_one(adapter, s, opts, &plan, true, emit))
    };
    // The head scene's views are written as they arrive; `drop_first` of them (the first
    // scene of a resumed run) are already stored.
    let mut consume = |i: usize, e: Event<Vec<EncodedView>, Option<SceneResult>>| {
        let r = match e {
            Event::Part(views) => {
                for v in &views {
                    if drop_first > 0 {
                        drop_first -= 1;
                        if drop_first == 0 {
                            resume::check_last_kept(out, v, rp.last.as_ref())?;
                        }
                        continue;
                    }
                    // A finished shard must not hold records of scenes the durable journal
                    // lacks (journal.rs: group commit).
                    if writer.will_finish_shard(v) {
                        journal.sync()?;
                    }
                    writer.push(v)?;
                }
                return Ok(true);
            }
            Event::End(r) => r,
        };
        let (Some(r), Some((scene, split))) = (r, todo.get(i)) else { return Ok(true) };
        if drop_first > 0 {
            return Err(resume::fewer_views(out, drop_first, r.counted));
        }
        if opts.strict {
            if let Some(first) = r.skips.first() {
                stopped = Some(first.clone());
                return Ok(false);
            }
        }
        let n = r.counted;
        let entry = JournalScene { scene: scene.name.clone(), views: n, skips: r.skips };
        journal.append(&entry)?;
        log.add_scene(dataset, &entry.scene, split.clone(), n, &entry.skips);
        bar.inc(1);
        bar.set_message(format!("{} views", writer.len()));
        Ok::<bool, IngestError>(true)
    };
    pipeline::ordered_streaming(&pool, todo.len(), window, &work, &mut consume)?;
    bar.finish_and_clear();
    log.sort();
    let log_path = out.join(INGEST_LOG_NAME);
    if let Some(entry) = stopped {
        log.stopped_at = Some(entry.clone());
        write_atomic(&log_path, &log.to_json(), opts.fsync)?;
        return Err(IngestError::Strict { entry: Box::new(entry) });
    }
    write_atomic(&log_path, &log.to_json(), opts.fsync)?;
    let counts = log.counts(dataset).cloned().unwrap_or_default();
    let meta = StoreMeta {
        format: STORE_FORMAT.to_owned(),
        version: 1,
        schema: VIEW_SCHEMA_NAME.to_owned(),
        dataset: dataset.to_owned(),
        description: adapter.description().to_owned(),
        metric: adapter.metric(),
        has_depth: adapter.has_depth(),
        manifest: plan.manifest.as_ref().map(|m| m.info.clone()),
        config: plan.config.clone(),
        config_xxh3: plan.config_xxh3.clone(),
        views: 0,
        scenes: Vec::new(),
        skipped: SkipTotals { frames: counts.skipped_frames, scenes: counts.scenes_skipped },
    };
    let split_of = |name: &str| {
        plan.selected
            .binary_search_by(|(s, _)| s.name.as_str().cmp(name))
            .ok()
            .and_then(|i| plan.selected.get(i))
            .and_then(|(_, split)| split.clone())
    };
    journal.sync()?;
    let meta = writer.finish(meta, split_of, opts.fsync)?;
    Ok(IngestReport { meta, log, resumed_scenes: start as u64, resumed_records: rp.records })
}

/// Whether `dir` holds shards of a view store (committed or not).
pub fn has_store_files(dir: &Path) -> bool {
    let first = dir.join(geloc_shard::shard_file_name(SHARD_PREFIX, 0));
    first.exists() || geloc_shard::writer::tmp_path_for(&first).exists()
}
