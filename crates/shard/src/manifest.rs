//! The manifest (docs/FORMAT.md section 9): the commit point of a shard set, and the
//! read side of a set ([`ShardSet`]): global record ids across shards, key lookup, and
//! verification of every shard against the manifest's counts and digests.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Result, ShardError};
use crate::reader::{Batch, ReadOptions, ShardReader};
use crate::schema::Schema;
use crate::view::Record;

/// File name of the manifest inside a shard-set directory.
pub const MANIFEST_NAME: &str = "manifest.json";
/// The manifest's `format` value.
pub const MANIFEST_FORMAT: &str = "geloc-shard-manifest";
/// Largest manifest accepted, in bytes.
pub const MAX_MANIFEST_BYTES: u64 = 256 << 20;

/// One shard's entry in the manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestShard {
    /// File name relative to the manifest's directory.
    pub file: String,
    /// Number of records.
    pub records: u64,
    /// File length.
    pub bytes: u64,
    /// xxh3 of the whole file, 16 lowercase hex digits.
    pub xxh3: String,
    /// Global id of the shard's record 0.
    pub first_record: u64,
}

/// The manifest of a shard set.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`MANIFEST_FORMAT`].
    pub format: String,
    /// Manifest version (1).
    pub version: u32,
    /// Schema of every shard.
    pub schema: Schema,
    /// Total records.
    pub record_count: u64,
    /// Shards in order.
    pub shards: Vec<ManifestShard>,
}

impl Manifest {
    /// Read and check a manifest file (format, version, counts).
    pub fn load(path: &Path) -> Result<Self> {
        let bad = |detail: String| ShardError::Manifest { path: path.to_path_buf(), detail };
        let len = std::fs::metadata(path).map_err(|e| ShardError::io(path, e))?.len();
        if len > MAX_MANIFEST_BYTES {
            return Err(bad(format!("{len} bytes, larger than {MAX_MANIFEST_BYTES}")));
        }
        let text = std::fs::read(path).map_err(|e| ShardError::io(path, e))?;
        let m: Manifest = serde_json::from_slice(&text).map_err(|e| bad(format!("JSON: {e}")))?;
        if m.format != MANIFEST_FORMAT || m.version != 1 {
            return Err(bad(format!("unsupported format {:?} version {}", m.format, m.version)));
        }
        m.schema.validate()?;
        let mut next = 0u64;
        for s in &m.shards {
            if s.first_record != next || s.file.contains('/') || s.file.contains("..") {
                return Err(bad(format!("shard entry {:?} inconsistent", s.file)));
            }
            next =
                next.checked_add(s.records).ok_or_else(|| bad("record count overflow".into()))?;
        }
        if next != m.record_count {
            return Err(bad(format!("record_count {} but shards hold {next}", m.record_count)));
        }
        Ok(m)
    }

    /// Pretty JSON with a trailing newline, as written to disk.
    pub fn to_json(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec_pretty(self).unwrap_or_default();
        v.push(b'\n');
        v
    }
}

/// A problem found by [`verify_manifest`].
#[derive(Debug)]
pub struct Problem {
    /// Shard file (or the manifest).
    pub path: PathBuf,
    /// Record id within the shard, when the problem is one record.
    pub record: Option<u64>,
    /// What is wrong.
    pub error: ShardError,
}

/// Verify a whole set: every shard opens, matches its manifest entry (schema, records,
/// bytes, xxh3), every record checksum and field decodes, and keys are unique across shards.
/// `Err` only when the manifest itself cannot be read.
pub fn verify_manifest(path: &Path, opts: ReadOptions) -> Result<Vec<Problem>> {
    let m = Manifest::load(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut problems = Vec::new();
    let mut keys: Vec<(String, PathBuf)> = Vec::new();
    for s in &m.shards {
        let sp = dir.join(&s.file);
        let mismatch = |detail: String| Problem {
            path: sp.clone(),
            record: None,
            error: ShardError::Manifest { path: sp.clone(), detail },
        };
        let r = match ShardReader::open_with(&sp, opts) {
            Ok(r) => r,
            Err(error) => {
                problems.push(Problem { path: sp.clone(), record: None, error });
                continue;
            }
        };
        if r.schema() != &m.schema {
            problems.push(mismatch("schema differs from the manifest".into()));
        }
        if r.len() != s.records {
            problems.push(mismatch(format!("{} records, manifest says {}", r.len(), s.records)));
        }
        if r.footer().file_len != s.bytes {
            problems.push(mismatch(format!(
                "{} bytes, manifest says {}",
                r.footer().file_len,
                s.bytes
            )));
        }
        let digest = format!("{:016x}", r.file_xxh3());
        if digest != s.xxh3 {
            problems.push(mismatch(format!("xxh3 {digest}, manifest says {}", s.xxh3)));
        }
        for (id, error) in r.verify_all().bad {
            problems.push(Problem { path: sp.clone(), record: Some(id), error });
        }
        for id in 0..r.len() {
            if let Ok(k) = r.key(id) {
                keys.push((k.to_owned(), sp.clone()));
            }
        }
    }
    keys.sort();
    for w in keys.windows(2) {
        if w[0].0 == w[1].0 {
            let error = ShardError::DuplicateKey { path: w[1].1.clone(), key: w[1].0.clone() };
            problems.push(Problem { path: w[1].1.clone(), record: None, error });
        }
    }
    Ok(problems)
}

/// An opened shard set: all shards of a manifest, addressed by global record id.
#[derive(Debug)]
pub struct ShardSet {
    manifest: Manifest,
    shards: Vec<ShardReader>,
}

impl ShardSet {
    /// Open every shard of the manifest (validating each; file digests are checked only by
    /// [`verify_manifest`]).
    pub fn open(manifest_path: impl AsRef<Path>, opts: ReadOptions) -> Result<Self> {
        let path = manifest_path.as_ref();
        let manifest = Manifest::load(path)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut shards = Vec::with_capacity(manifest.shards.len());
        for s in &manifest.shards {
            let r = ShardReader::open_with(dir.join(&s.file), opts)?;
            if r.len() != s.records
                || r.schema() != &manifest.schema
                || r.footer().file_len != s.bytes
            {
                let detail = "shard disagrees with the manifest (records, bytes or schema)".into();
                return Err(ShardError::Manifest { path: r.path().to_path_buf(), detail });
            }
            shards.push(r);
        }
        Ok(ShardSet { manifest, shards })
    }
    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }
    /// The schema.
    pub fn schema(&self) -> &Schema {
        &self.manifest.schema
    }
    /// Total records.
    pub fn len(&self) -> u64 {
        self.manifest.record_count
    }
    /// True when there are no records.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The shard readers in order.
    pub fn shards(&self) -> &[ShardReader] {
        &self.shards
    }
    /// (shard index, record id within the shard) of a global id.
    pub fn locate(&self, global: u64) -> Option<(usize, u64)> {
        let i =
            self.manifest.shards.partition_point(|s| s.first_record <= global).checked_sub(1)?;
        let s = &self.manifest.shards[i];
        (global - s.first_record < s.records).then_some((i, global - s.first_record))
    }
    /// Record by global id (checksum verified).
    pub fn get(&self, global: u64) -> Result<Record<'_>> {
        let (i, local) = self.locate(global).ok_or_else(|| ShardError::OutOfRange {
            path: PathBuf::from(MANIFEST_NAME),
            id: global,
            count: self.len(),
        })?;
        self.shards[i].get(local)
    }
    /// Read many records by global id, visiting them in (shard, offset) order; results come
    /// back in request order. Under [`crate::VerifyPolicy::SkipAndCount`] (set when opening)
    /// corrupt records are `None` and their global ids are listed in `skipped`.
    pub fn read_batch(&self, ids: &[u64]) -> Result<Batch<'_>> {
        let mut order: Vec<usize> = (0..ids.len()).collect();
        order.sort_by_key(|&i| ids[i]);
        let mut records: Vec<Option<Record<'_>>> = (0..ids.len()).map(|_| None).collect();
        let mut skipped = Vec::new();
        for i in order {
            let (s, local) = self.locate(ids[i]).ok_or_else(|| ShardError::OutOfRange {
                path: PathBuf::from(MANIFEST_NAME),
                id: ids[i],
                count: self.len(),
            })?;
            let shard = &self.shards[s];
            match shard.read_batch(&[local]) {
                Ok(mut b) if b.skipped.is_empty() => records[i] = b.records.pop().flatten(),
                Ok(_) => skipped.push(ids[i]),
                Err(e) => return Err(e),
            }
        }
        Ok(Batch { records, skipped })
    }

    /// Global id of the record with this key.
    pub fn find_key(&self, key: &str) -> Option<u64> {
        self.shards
            .iter()
            .zip(&self.manifest.shards)
            .find_map(|(r, s)| r.find_key(key).map(|local| s.first_record + local))
    }
}
