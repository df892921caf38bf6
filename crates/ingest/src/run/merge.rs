//! Merging the view stores of `geloc ingest --partition i/N` runs into the store a single
//! run writes (`geloc merge ingest`).
//!
//! Each partition store holds the scenes of one partition, in store order, and records the
//! whole selection (`scene_count`, `scenes_xxh3`) plus `config.partition = {index, count}`.
//! [`merge_stores`] checks that the inputs are complete stores of the same configuration and
//! exactly the partitions `0..N`, then writes: the scenes' records in store order (stored
//! bytes copied, shards rolled over as a single run does), `ingest_journal.jsonl`,
//! `ingest_log.json`, `store.json` (configuration without `partition`) and last
//! `manifest.json`. Every file is byte-identical to an unpartitioned run's. A rerun after an
//! interruption keeps the completed shards.

use std::path::{Path, PathBuf};

use geloc_shard::merge::{check_runs, push_runs, Run};
use geloc_shard::{SetOptions, ShardSetWriter, MANIFEST_NAME};

use super::journal::{read_journal, Journal, JournalScene, JOURNAL_NAME};
use super::IngestError;
use crate::ingest_log::{IngestLog, INGEST_LOG_NAME};
use crate::store::writer::{config_hash, meta_json, write_atomic};
use crate::store::{
    view_schema, xxh3_hex, SceneEntry, SkipTotals, StoreError, StoreMeta, StoreOptions,
    ViewStoreReader, SHARD_PREFIX, STORE_META_NAME,
};

/// The `config` key holding `{"index": i, "count": N}` in a partition store.
pub const PARTITION_KEY: &str = "partition";
/// Largest `ingest_log.json` read back, in bytes.
pub const MAX_LOG_BYTES: u64 = 1 << 32;

/// What [`merge_stores`] wrote.
#[derive(Debug, Clone)]
pub struct MergeReport {
    /// `store.json` of the merged store.
    pub meta: StoreMeta,
    /// Its ingest log.
    pub log: IngestLog,
    /// Number of partitions merged.
    pub partitions: u64,
}

/// One opened partition store.
struct Part {
    dir: PathBuf,
    store: ViewStoreReader,
    index: u64,
    count: u64,
    journal: Vec<JournalScene>,
    log: IngestLog,
}

fn merr(path: &Path, detail: impl Into<String>) -> IngestError {
    IngestError::Merge { path: path.to_path_buf(), detail: detail.into() }
}

/// `(index, count)` of a store's configuration (0/1 without a `partition` key).
pub fn partition_of_config(config: &serde_json::Value) -> Option<(u64, u64)> {
    match config.get(PARTITION_KEY) {
        None => Some((0, 1)),
        Some(p) => {
            let (i, n) = (p.get("index")?.as_u64()?, p.get("count")?.as_u64()?);
            (n > 0 && i < n).then_some((i, n))
        }
    }
}

fn without_partition(config: &serde_json::Value) -> serde_json::Value {
    let mut c = config.clone();
    if let Some(o) = c.as_object_mut() {
        o.remove(PARTITION_KEY);
    }
    c
}

fn read_log(dir: &Path) -> Result<IngestLog, IngestError> {
    let path = dir.join(INGEST_LOG_NAME);
    let len = std::fs::metadata(&path).map_err(|e| merr(&path, e.to_string()))?.len();
    if len > MAX_LOG_BYTES {
        return Err(merr(&path, format!("{len} bytes, larger than {MAX_LOG_BYTES}")));
    }
    let bytes = std::fs::read(&path).map_err(|e| merr(&path, e.to_string()))?;
    serde_json::from_slice(&bytes).map_err(|e| merr(&path, format!("ingest log JSON: {e}")))
}

fn open_part(dir: &Path) -> Result<Part, IngestError> {
    let store = ViewStoreReader::open(dir).map_err(|e| merr(dir, e.to_string()))?;
    let meta = store.meta();
    let (index, count) = partition_of_config(&meta.config)
        .ok_or_else(|| merr(dir, "store.json: config.partition is not {index, count}"))?;
    let jpath = dir.join(JOURNAL_NAME);
    let (hash, journal) = read_journal(&jpath)?
        .ok_or_else(|| merr(&jpath, "missing ingest journal (not written by geloc ingest?)"))?;
    if hash != meta.config_xxh3 {
        return Err(merr(&jpath, "journal and store.json disagree on config_xxh3"));
    }
    let log = read_log(dir)?;
    if log.stopped_at.is_some() {
        return Err(merr(dir, "the ingest log says --strict stopped this run"));
    }
    Ok(Part { dir: dir.to_path_buf(), store, index, count, journal, log })
}

/// Checks across partitions: same configuration and metadata, partitions exactly `0..N`.
fn check_parts(parts: &[Part]) -> Result<(serde_json::Value, u64), IngestError> {
    let Some(first) = parts.first() else {
        return Err(merr(Path::new("."), "no partition stores given"));
    };
    let m0 = first.store.meta();
    let config = without_partition(&m0.config);
    let n = first.count;
    let mut seen = vec![false; usize::try_from(n).unwrap_or(usize::MAX).min(1 << 20)];
    if seen.len() as u64 != n {
        return Err(merr(&first.dir, format!("{n} partitions is too many")));
    }
    for p in parts {
        let m = p.store.meta();
        let same = m.dataset == m0.dataset
            && m.description == m0.description
            && m.metric == m0.metric
            && m.has_depth == m0.has_depth
            && m.manifest == m0.manifest
            && without_partition(&m.config) == config;
        if !same {
            return Err(merr(
                &p.dir,
                format!("configuration differs from {}", first.dir.display()),
            ));
        }
        if p.count != n {
            return Err(merr(
                &p.dir,
                format!("partition {}/{} among partitions of {n}", p.index, p.count),
            ));
        }
        let slot = &mut seen[p.index as usize];
        if *slot {
            return Err(merr(&p.dir, format!("partition {}/{n} given twice", p.index)));
        }
        *slot = true;
    }
    let missing: Vec<String> =
        seen.iter().enumerate().filter(|(_, s)| !**s).map(|(i, _)| format!("{i}/{n}")).collect();
    if !missing.is_empty() {
        return Err(merr(&first.dir, format!("partitions missing: {}", missing.join(", "))));
    }
    Ok((config, n))
}

/// Merge the partition stores `parts` (any order) into the store directory `out`.
/// `fsync = false` only in tests.
pub fn merge_stores(
    parts: &[PathBuf],
    out: &Path,
    fsync: bool,
) -> Result<MergeReport, IngestError> {
    let out_abs = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    let mut opened = Vec::with_capacity(parts.len());
    for d in parts {
        if std::path::absolute(d).ok().as_deref() == Some(out_abs.as_path()) {
            return Err(merr(out, "the output directory is one of the inputs"));
        }
        opened.push(open_part(d)?);
    }
    let (config, n) = check_parts(&opened)?;
    let config_xxh3 = config_hash(&config);
    let m0 = opened[0].store.meta().clone();
    let dataset = m0.dataset.clone();

    // Journal scenes: the whole selection, in store order, each from its own partition.
    let mut scenes: Vec<(&JournalScene, usize)> = Vec::new();
    for (k, p) in opened.iter().enumerate() {
        for s in &p.journal {
            if partition_of_key_scene(&dataset, &s.scene, p.count) != p.index {
                return Err(merr(
                    &p.dir,
                    format!("scene {:?} is not in partition {}/{}", s.scene, p.index, p.count),
                ));
            }
            scenes.push((s, k));
        }
    }
    scenes.sort_by(|a, b| a.0.scene.cmp(&b.0.scene));
    if let Some(w) = scenes.windows(2).find(|w| w[0].0.scene == w[1].0.scene) {
        return Err(merr(
            &opened[w[1].1].dir,
            format!("scene {:?} in two partitions", w[1].0.scene),
        ));
    }
    let names: Vec<&str> = scenes.iter().map(|(s, _)| s.scene.as_str()).collect();
    let want_count = config.get("scene_count").and_then(serde_json::Value::as_u64);
    let want_hash = config.get("scenes_xxh3").and_then(serde_json::Value::as_str);
    if want_count != Some(names.len() as u64)
        || want_hash != Some(xxh3_hex(names.join("\n").as_bytes()).as_str())
    {
        return Err(merr(
            &opened[0].dir,
            format!(
                "the partitions hold {} scenes, not the {} selected scenes of the configuration",
                names.len(),
                want_count.unwrap_or(0)
            ),
        ));
    }

    // Records: scene runs in store order.
    let mut entries: Vec<(&SceneEntry, usize)> = Vec::new();
    for (k, p) in opened.iter().enumerate() {
        entries.extend(p.store.scenes().iter().map(|s| (s, k)));
    }
    entries.sort_by(|a, b| a.0.name.cmp(&b.0.name));
    let runs: Vec<Run<'_>> = entries
        .iter()
        .map(|(s, k)| {
            Run::new(opened[*k].store.shard_set(), s.first_record..s.first_record + s.views)
        })
        .collect();
    let mut first_record = 0u64;
    let merged_scenes: Vec<SceneEntry> = entries
        .iter()
        .map(|(s, _)| {
            let e = SceneEntry { first_record, ..(*s).clone() };
            first_record += s.views;
            e
        })
        .collect();
    let schema = view_schema();
    check_runs(out, &schema, &runs).map_err(StoreError::from)?;
    let store_opts: StoreOptions = config
        .get("store")
        .cloned()
        .map(serde_json::from_value)
        .transpose()
        .map_err(|e| merr(&opened[0].dir, format!("store.json: config.store: {e}")))?
        .unwrap_or_default();

    // Refuse a directory holding another store; keep an interrupted merge's shards.
    let journal_path = out.join(JOURNAL_NAME);
    let earlier = read_journal(&journal_path)?;
    super::resume::check_foreign(out, earlier.as_ref().map(|(h, _)| h.as_str()), &config_xxh3)?;
    let set_opts = SetOptions {
        prefix: SHARD_PREFIX.to_owned(),
        target_shard_bytes: store_opts.target_shard_bytes,
        fsync,
        ..SetOptions::default()
    };
    let mut w = ShardSetWriter::create(out, &schema, set_opts).map_err(StoreError::from)?;
    remove_if_exists(&out.join(STORE_META_NAME))?;
    push_runs(&mut w, &runs).map_err(StoreError::from)?;

    let done: Vec<JournalScene> = scenes.iter().map(|(s, _)| (*s).clone()).collect();
    drop(Journal::create(&journal_path, &config_xxh3, &done, fsync)?);
    let listed = opened[0].log.counts(&dataset).map_or(0, |c| c.scenes_listed);
    if opened.iter().any(|p| p.log.counts(&dataset).map(|c| c.scenes_listed) != Some(listed)) {
        return Err(merr(
            &opened[0].dir,
            "the partitions' ingest logs list different scene counts",
        ));
    }
    let mut log = IngestLog::new(&dataset, listed, done.len() as u64);
    for (s, k) in &scenes {
        let split = opened[*k].log.scenes.get(&s.scene).and_then(|c| c.split.clone());
        log.add_scene(&dataset, &s.scene, split, s.views, &s.skips);
    }
    log.sort();
    write_atomic(&out.join(INGEST_LOG_NAME), &log.to_json(), fsync)?;
    let counts = log.counts(&dataset).cloned().unwrap_or_default();
    let meta = StoreMeta {
        config,
        config_xxh3,
        views: first_record,
        scenes: merged_scenes,
        skipped: SkipTotals { frames: counts.skipped_frames, scenes: counts.scenes_skipped },
        ..m0
    };
    write_atomic(&out.join(STORE_META_NAME), &meta_json(&meta), fsync)?;
    w.finish().map_err(StoreError::from)?;
    debug_assert!(out.join(MANIFEST_NAME).exists());
    Ok(MergeReport { meta, log, partitions: n })
}

fn partition_of_key_scene(dataset: &str, scene: &str, n: u64) -> u64 {
    geloc_core::partition::partition_of_key(&geloc_core::partition::scene_key(dataset, scene), n)
}

fn remove_if_exists(path: &Path) -> Result<(), StoreError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(StoreError::Io { path: path.to_path_buf(), source: e }),
    }
}
