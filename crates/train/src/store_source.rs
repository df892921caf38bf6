//! The geloc-ingest view stores as the builder and the miner read them: [`StreamingStore`]
//! (one store, bounded resident memory) and [`StoreViews`] (several stores addressed by
//! dataset, a [`ViewSource`]). A view key `dataset/scene/frame` is looked up in the store of
//! its dataset, inside the record range of its scene.
//!
//! # Resident memory
//!
//! The shard reader memory-maps whole shard files. Every page of a record that was read
//! stays in the process's resident set (as file-backed RSS) until its mapping is dropped, so
//! reading a whole store through one `ViewStoreReader` makes the peak RSS grow with the store
//! (about its size). A [`StreamingStore`] opens shards lazily and drops every mapping once
//! [`StreamingStore::release_bytes`] of record bytes have been read through it (default
//! [`DEFAULT_RELEASE_BYTES`]); the next read opens the shard again (validating its index,
//! `O(records in the shard)`, so at most `shard bytes / release_bytes` reopens per shard).
//! What a store keeps mapped is therefore bounded by `release_bytes` plus the records being
//! decoded plus the index, order and key tables of the open shards (56 bytes + the key per
//! record), whatever the store's size.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use geloc_ingest::store::reader::{decode_record, load_meta};
use geloc_ingest::store::{view_schema, SceneEntry, StoreError, StoreMeta, StoredView};
use geloc_shard::{Manifest, ReadOptions, ShardError, ShardReader, MANIFEST_NAME};

use crate::source::{split_key, SourceView, ViewSource};
use crate::TrainError;

/// Largest decoded image accepted from a store, pixels (bounds the RGB allocation).
pub const MAX_SOURCE_PIXELS: u64 = 1 << 26;

/// Record bytes read through a [`StreamingStore`] after which its shard mappings are dropped.
pub const DEFAULT_RELEASE_BYTES: u64 = 4 << 20;

/// The mapped shards of a store and the record bytes read since they were mapped.
#[derive(Debug, Default)]
struct Mapped {
    shards: Vec<Option<Arc<ShardReader>>>,
    read: u64,
}

/// One view store read with bounded resident memory (see the module docs).
#[derive(Debug)]
pub struct StreamingStore {
    dir: PathBuf,
    meta: StoreMeta,
    manifest: Manifest,
    opts: ReadOptions,
    release_bytes: u64,
    mapped: Mutex<Mapped>,
}

impl StreamingStore {
    /// Open a store (its directory, or its `store.json` or `manifest.json`) with default
    /// read options and [`DEFAULT_RELEASE_BYTES`].
    pub fn open(path: impl AsRef<Path>) -> Result<Self, StoreError> {
        Self::open_with(path, ReadOptions::default(), DEFAULT_RELEASE_BYTES)
    }

    /// Open with explicit shard read options and release threshold (bytes, at least 1).
    /// `store.json` and `manifest.json` are read and checked against each other; shard files
    /// are opened (and validated) when first read.
    pub fn open_with(
        path: impl AsRef<Path>,
        opts: ReadOptions,
        release_bytes: u64,
    ) -> Result<Self, StoreError> {
        let path = path.as_ref();
        let dir = if path.is_dir() {
            path.to_path_buf()
        } else {
            path.parent().unwrap_or(Path::new(".")).to_path_buf()
        };
        let meta = load_meta(&dir)?;
        let mpath = dir.join(MANIFEST_NAME);
        let manifest = Manifest::load(&mpath)?;
        let bad = |detail: String| StoreError::Meta { path: mpath.clone(), detail };
        if manifest.schema != view_schema() {
            return Err(bad(format!("schema {:?} is not the view schema", manifest.schema.name)));
        }
        if manifest.record_count != meta.views {
            let n = manifest.record_count;
            return Err(bad(format!("{n} records, store.json says {}", meta.views)));
        }
        let mapped = Mapped { shards: vec![None; manifest.shards.len()], read: 0 };
        Ok(Self {
            dir,
            meta,
            manifest,
            opts,
            release_bytes: release_bytes.max(1),
            mapped: Mutex::new(mapped),
        })
    }

    /// The store directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `store.json`.
    pub fn meta(&self) -> &StoreMeta {
        &self.meta
    }

    /// Scenes in store order.
    pub fn scenes(&self) -> &[SceneEntry] {
        &self.meta.scenes
    }

    /// The scene called `name`.
    pub fn scene(&self, name: &str) -> Option<&SceneEntry> {
        let s = &self.meta.scenes;
        s.binary_search_by(|e| e.name.as_str().cmp(name)).ok().and_then(|i| s.get(i))
    }

    /// Record bytes read after which the shard mappings are dropped.
    pub fn release_bytes(&self) -> u64 {
        self.release_bytes
    }

    /// Number of shard files mapped right now (for tests and diagnostics).
    pub fn mapped_shards(&self) -> usize {
        self.lock().shards.iter().filter(|s| s.is_some()).count()
    }

    fn lock(&self) -> MutexGuard<'_, Mapped> {
        self.mapped.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// (shard index, record id within it) of global id `id`.
    fn locate(&self, id: u64) -> Option<(usize, u64)> {
        let shards = &self.manifest.shards;
        let i = shards.partition_point(|s| s.first_record <= id).checked_sub(1)?;
        let s = shards.get(i)?;
        (id - s.first_record < s.records).then_some((i, id - s.first_record))
    }

    /// Shard `i`, mapped now if it is not.
    fn shard(&self, i: usize) -> Result<Arc<ShardReader>, StoreError> {
        if let Some(Some(r)) = self.lock().shards.get(i) {
            return Ok(Arc::clone(r));
        }
        let entry = self.manifest.shards.get(i).ok_or_else(|| StoreError::Meta {
            path: self.dir.join(MANIFEST_NAME),
            detail: format!("no shard {i}"),
        })?;
        let r = ShardReader::open_with(self.dir.join(&entry.file), self.opts)?;
        if r.len() != entry.records
            || r.schema() != &self.manifest.schema
            || r.footer().file_len != entry.bytes
        {
            let detail = "shard disagrees with the manifest (records, bytes or schema)".into();
            return Err(ShardError::Manifest { path: r.path().to_path_buf(), detail }.into());
        }
        let r = Arc::new(r);
        if let Some(slot) = self.lock().shards.get_mut(i) {
            *slot = Some(Arc::clone(&r));
        }
        Ok(r)
    }

    /// Count `bytes` read; drop every mapping once the threshold is reached (readers in use
    /// by other threads stay valid until they finish: they hold their own `Arc`).
    fn account(&self, bytes: u64) {
        let mut m = self.lock();
        m.read = m.read.saturating_add(bytes);
        if m.read >= self.release_bytes {
            m.read = 0;
            m.shards.iter_mut().for_each(|s| *s = None);
        }
    }

    /// Number of views.
    pub fn len(&self) -> u64 {
        self.meta.views
    }

    /// True when the store holds no views.
    pub fn is_empty(&self) -> bool {
        self.meta.views == 0
    }

    /// The view with global id `id` (store order), checksum verified.
    pub fn view(&self, id: u64) -> Result<StoredView, StoreError> {
        let (i, local) = self.locate(id).ok_or_else(|| ShardError::OutOfRange {
            path: self.dir.join(MANIFEST_NAME),
            id,
            count: self.len(),
        })?;
        let shard = self.shard(i)?;
        let (v, n) = {
            let rec = shard.get(local)?;
            (decode_record(shard.path(), &rec)?, rec.stored_bytes().len() as u64)
        };
        drop(shard);
        self.account(n);
        Ok(v)
    }

    /// Global id of the view with key `dataset/scene/frame`, searched in its scene's records
    /// only (`None` when the store has no such scene or view).
    pub fn find(&self, key: &str) -> Result<Option<u64>, StoreError> {
        let Some((scene, _)) = key.rsplit_once('/') else { return Ok(None) };
        let Some(name) = scene.strip_prefix(&self.meta.dataset).and_then(|s| s.strip_prefix('/'))
        else {
            return Ok(None);
        };
        let Some(entry) = self.scene(name) else { return Ok(None) };
        let (first, end) = (entry.first_record, entry.first_record + entry.views);
        let mut id = first;
        while id < end {
            let Some((i, local)) = self.locate(id) else { break };
            let shard = self.shard(i)?;
            let start = self.manifest.shards.get(i).map_or(0, |s| s.first_record);
            if let Some(found) = shard.find_key(key).map(|l| start + l) {
                return Ok((first..end).contains(&found).then_some(found));
            }
            id = start + shard.len().max(local + 1);
        }
        Ok(None)
    }

    /// The view with this key, if present.
    pub fn get(&self, key: &str) -> Result<Option<StoredView>, StoreError> {
        self.find(key)?.map(|id| self.view(id)).transpose()
    }

    /// The views of scene `name` in frame order (`None` if the store has no such scene).
    pub fn scene_views(
        &self,
        name: &str,
    ) -> Option<impl Iterator<Item = Result<StoredView, StoreError>> + '_> {
        let s = self.scene(name)?;
        Some((s.first_record..s.first_record + s.views).map(|id| self.view(id)))
    }
}

/// Several view stores, addressed by dataset.
#[derive(Debug)]
pub struct StoreViews {
    stores: Vec<(String, StreamingStore)>,
}

impl StoreViews {
    /// Open view stores (directories, or their `store.json` / `manifest.json`). Two stores of
    /// the same dataset are refused.
    pub fn open(paths: &[impl AsRef<Path>]) -> Result<Self, TrainError> {
        let mut stores: Vec<(String, StreamingStore)> = Vec::new();
        for p in paths {
            let r = StreamingStore::open(p.as_ref()).map_err(|e| TrainError::Source {
                key: p.as_ref().display().to_string(),
                detail: e.to_string(),
            })?;
            let ds = r.meta().dataset.clone();
            if stores.iter().any(|(d, _)| *d == ds) {
                return Err(TrainError::Option(format!("two view stores of dataset '{ds}'")));
            }
            stores.push((ds, r));
        }
        stores.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(Self { stores })
    }

    /// The datasets held, sorted.
    pub fn datasets(&self) -> Vec<&str> {
        self.stores.iter().map(|(d, _)| d.as_str()).collect()
    }

    /// The store of `dataset`.
    pub fn store(&self, dataset: &str) -> Option<&StreamingStore> {
        self.stores.iter().find(|(d, _)| d == dataset).map(|(_, s)| s)
    }
}

impl ViewSource for StoreViews {
    fn view(&self, key: &str) -> Result<SourceView, TrainError> {
        let err = |detail: String| TrainError::Source { key: key.into(), detail };
        let (dataset, _, _) = split_key(key)?;
        let r = self
            .store(dataset)
            .ok_or_else(|| err(format!("no view store of dataset '{dataset}'")))?;
        let v = r
            .get(key)
            .map_err(|e| err(e.to_string()))?
            .ok_or_else(|| err("not in the store".into()))?;
        let rgb = v.decode_rgb8(MAX_SOURCE_PIXELS).map_err(|e| err(e.to_string()))?;
        if (rgb.width, rgb.height) != (v.width, v.height) {
            return Err(err(format!(
                "image is {}x{}, the record says {}x{}",
                rgb.width, rgb.height, v.width, v.height
            )));
        }
        Ok(SourceView {
            rgb: rgb.data,
            width: v.width as usize,
            height: v.height as usize,
            depth: v.depth,
            k: v.intrinsics,
            world_from_cam: v.world_from_cam,
            world_from_cam_rows: v.world_from_cam_matrix,
            metric: v.metric,
        })
    }
}
