//! The shard-set writer: rollover by size, the manifest as the commit point, and resumption
//! after a crash (completed shards are verified against the input and kept; `.tmp` files are
//! discarded). Identical input gives identical bytes.

use std::path::{Path, PathBuf};

use crate::encoded::{schema_fingerprint, EncodedRecord, RecordEncoder};
use crate::error::{Result, ShardError};
use crate::format::SHARD_EXT;
use crate::manifest::{Manifest, ManifestShard, MANIFEST_FORMAT, MANIFEST_NAME};
use crate::reader::{ReadOptions, ShardReader};
use crate::record::{encode, OwnedRecord};
use crate::schema::{Limits, Schema};
use crate::writer::{sync_dir, tmp_path_for, ShardSummary, ShardWriter};

/// Options of a [`ShardSetWriter`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetOptions {
    /// File name prefix: shards are `<prefix>-NNNNN.gshd`.
    pub prefix: String,
    /// Roll over when the next record would take the record bytes past this.
    pub target_shard_bytes: u64,
    /// Roll over after this many records.
    pub max_records_per_shard: u64,
    /// Limits applied to records.
    pub limits: Limits,
    /// fsync files and directory (turn off only in tests).
    pub fsync: bool,
}

impl Default for SetOptions {
    fn default() -> Self {
        SetOptions {
            prefix: "shard".into(),
            target_shard_bytes: 256 << 20,
            max_records_per_shard: 1 << 24,
            limits: Limits::default(),
            fsync: true,
        }
    }
}

/// A record to append: freshly encoded, or stored bytes copied from another shard.
enum Payload<'e, 'r> {
    Encoded(&'e crate::record::Encoded<'r>),
    /// Encoded by a [`RecordEncoder`], xxh3 already known.
    Ready(&'e crate::record::Encoded<'r>, u64),
    Stored(&'e [u8]),
}

enum Current {
    None,
    Writing(Box<ShardWriter>),
    /// Re-checking a completed shard from an earlier run: next record id and record bytes.
    Matching {
        reader: Box<ShardReader>,
        pos: u64,
        data: u64,
    },
}

/// Writes a directory of shards plus `manifest.json`.
pub struct ShardSetWriter {
    dir: PathBuf,
    schema: Schema,
    fingerprint: u64,
    opts: SetOptions,
    kept: Vec<Option<(ShardReader, ShardSummary)>>,
    current: Current,
    done: Vec<ShardSummary>,
}

impl std::fmt::Debug for ShardSetWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShardSetWriter")
            .field("dir", &self.dir)
            .field("done", &self.done.len())
            .finish()
    }
}

/// `<prefix>-NNNNN.gshd`.
pub fn shard_file_name(prefix: &str, index: usize) -> String {
    format!("{prefix}-{index:05}.{SHARD_EXT}")
}

fn remove(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(ShardError::io(path, e)),
    }
}

impl ShardSetWriter {
    /// Open `dir` for writing. Removes the manifest (the set is uncommitted until
    /// [`ShardSetWriter::finish`]) and partial `.tmp` shards; keeps leading completed shards
    /// that verify cleanly with this schema (they are compared with the input as it is pushed).
    pub fn create(dir: impl AsRef<Path>, schema: &Schema, opts: SetOptions) -> Result<Self> {
        schema.validate()?;
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir_all(&dir).map_err(|e| ShardError::io(&dir, e))?;
        remove(&dir.join(MANIFEST_NAME))?;
        let mut kept = Vec::new();
        let mut index = 0usize;
        let read_opts = ReadOptions { limits: opts.limits, ..ReadOptions::default() };
        loop {
            let path = dir.join(shard_file_name(&opts.prefix, index));
            remove(&tmp_path_for(&path))?;
            if !path.exists() {
                // Also clear a stray `.tmp` of the next index; later files are left to finish().
                remove(&tmp_path_for(&dir.join(shard_file_name(&opts.prefix, index + 1))))?;
                break;
            }
            let ok = ShardReader::open_with(&path, read_opts)
                .ok()
                .filter(|r| r.schema() == schema && r.verify_all().bad.is_empty());
            let Some(r) = ok else { break };
            let summary = ShardSummary {
                path: path.clone(),
                records: r.len(),
                bytes: r.footer().file_len,
                xxh3: r.file_xxh3(),
            };
            kept.push(Some((r, summary)));
            index += 1;
        }
        if opts.fsync {
            sync_dir(&dir)?;
        }
        Ok(ShardSetWriter {
            dir,
            schema: schema.clone(),
            fingerprint: schema_fingerprint(schema),
            opts,
            kept,
            current: Current::None,
            done: Vec::new(),
        })
    }

    /// Records held by the completed shards kept from an earlier run.
    pub fn committed_records(&self) -> u64 {
        self.kept.iter().flatten().map(|(r, _)| r.len()).sum()
    }

    /// Accept every kept shard without re-pushing its records (call before the first push);
    /// returns how many records the caller must skip.
    pub fn skip_committed(&mut self) -> Result<u64> {
        if !matches!(self.current, Current::None) || !self.done.is_empty() {
            let detail = "skip_committed must be called before the first push".into();
            return Err(ShardError::Manifest { path: self.dir.clone(), detail });
        }
        let n = self.committed_records();
        for k in self.kept.iter_mut() {
            if let Some((_, s)) = k.take() {
                self.done.push(s);
            }
        }
        Ok(n)
    }

    fn close_current(&mut self) -> Result<()> {
        match std::mem::replace(&mut self.current, Current::None) {
            Current::None => {}
            Current::Writing(w) => self.done.push(w.finish()?),
            Current::Matching { reader, pos, .. } => {
                if pos != reader.len() {
                    let detail = format!(
                        "it holds {} records, the input ends its shard after {pos}",
                        reader.len()
                    );
                    return Err(ShardError::ResumeMismatch {
                        path: reader.path().to_path_buf(),
                        detail,
                    });
                }
                let i = self.done.len();
                let s = self.kept.get_mut(i).and_then(Option::take).map(|(_, s)| s);
                let s = s.ok_or_else(|| ShardError::ResumeMismatch {
                    path: reader.path().to_path_buf(),
                    detail: "kept shard missing".into(),
                })?;
                self.done.push(s);
            }
        }
        Ok(())
    }

    fn open_next(&mut self) -> Result<()> {
        let i = self.done.len();
        if let Some(Some((r, _))) = self.kept.get(i) {
            let reader = ShardReader::open_with(
                r.path(),
                ReadOptions { limits: self.opts.limits, ..Default::default() },
            )?;
            self.current = Current::Matching { reader: Box::new(reader), pos: 0, data: 0 };
        } else {
            let path = self.dir.join(shard_file_name(&self.opts.prefix, i));
            let w =
                ShardWriter::create_opts(&path, &self.schema, self.opts.limits, self.opts.fsync)?;
            self.current = Current::Writing(Box::new(w));
        }
        Ok(())
    }

    /// Append a record (rolling over to a new shard when the current one is full).
    pub fn push(&mut self, rec: &OwnedRecord) -> Result<()> {
        let enc = encode(&self.schema, rec, &self.opts.limits)?;
        self.push_payload(&rec.key, Payload::Encoded(&enc))
    }

    /// An encoder for this writer's schema and limits, whose records
    /// [`ShardSetWriter::push_encoded`] accepts; clone it into worker threads.
    pub fn encoder(&self) -> Result<RecordEncoder> {
        RecordEncoder::new(&self.schema, self.opts.limits)
    }

    /// Append a record encoded by a [`RecordEncoder`] of this writer's schema and limits
    /// (else an error); the bytes written are those [`ShardSetWriter::push`] writes for the
    /// record. Only the offset and the index entry are made here.
    pub fn push_encoded(&mut self, rec: &EncodedRecord) -> Result<()> {
        rec.check_for(self.fingerprint, &self.opts.limits, &self.dir)?;
        self.push_payload(rec.key(), Payload::Ready(rec.encoded(), rec.xxh3()))
    }

    /// Append a record read from another shard of the same schema, copying its stored
    /// bytes (checksum verified when it was read) instead of re-encoding it; the result is
    /// byte-identical to pushing the decoded record. Used by [`crate::merge`].
    pub fn push_stored(&mut self, rec: &crate::view::Record<'_>) -> Result<()> {
        let stored = rec.stored_bytes();
        if stored.len() % 8 != 0 {
            let detail =
                format!("record '{}' has {} bytes, not a multiple of 8", rec.key(), stored.len());
            return Err(ShardError::Malformed { path: self.dir.clone(), detail });
        }
        self.push_payload(rec.key(), Payload::Stored(stored))
    }

    /// Whether the current shard is full for a record of `len` bytes (the next push then
    /// closes it first).
    fn full_for(&self, len: u64) -> bool {
        let (count, data) = match &self.current {
            Current::None => (0, 0),
            Current::Writing(w) => (w.len(), w.data_bytes()),
            Current::Matching { pos, data, .. } => (*pos, *data),
        };
        count > 0
            && (data.saturating_add(len) > self.opts.target_shard_bytes
                || count >= self.opts.max_records_per_shard)
    }

    /// True when pushing a record of `record_len` stored bytes (e.g.
    /// [`EncodedRecord::len`]) will first finish a shard this writer wrote (fsync and rename:
    /// its records become durable). A caller keeping its own log of what is stored, such as
    /// ingest's journal, makes that log durable before such a push. Re-checked shards of an
    /// earlier run are already complete and do not count.
    pub fn will_finish_shard(&self, record_len: u64) -> bool {
        matches!(self.current, Current::Writing(_)) && self.full_for(record_len)
    }

    fn push_payload(&mut self, key: &str, payload: Payload<'_, '_>) -> Result<()> {
        let (len, xxh3) = match &payload {
            Payload::Encoded(enc) => (enc.len(), enc.xxh3()),
            Payload::Ready(enc, xxh3) => (enc.len(), *xxh3),
            Payload::Stored(b) => (b.len() as u64, crate::hash::xxh3_64(b)),
        };
        if self.full_for(len) {
            self.close_current()?;
        }
        if matches!(self.current, Current::None) {
            self.open_next()?;
        }
        match &mut self.current {
            Current::Writing(w) => match payload {
                Payload::Encoded(enc) | Payload::Ready(enc, _) => {
                    w.push_encoded(key, enc, xxh3)?;
                }
                Payload::Stored(b) => {
                    w.push_stored(key, b, xxh3)?;
                }
            },
            Current::Matching { reader, pos, data } => {
                let mismatch = |detail: String| ShardError::ResumeMismatch {
                    path: reader.path().to_path_buf(),
                    detail,
                };
                if *pos >= reader.len() {
                    return Err(mismatch(format!(
                        "the input puts more than {} records in it",
                        reader.len()
                    )));
                }
                let e = reader.entry(*pos)?;
                let same = e.length == len && e.xxh3 == xxh3 && reader.key(*pos)? == key;
                if !same {
                    return Err(mismatch(format!("record {} ('{key}') differs", *pos)));
                }
                *pos += 1;
                *data += len;
            }
            Current::None => {}
        }
        Ok(())
    }

    /// Finish the last shard, remove stale shards of earlier runs, write the manifest (the
    /// commit point) and return it.
    pub fn finish(mut self) -> Result<Manifest> {
        self.close_current()?;
        let mut index = self.done.len();
        loop {
            let path = self.dir.join(shard_file_name(&self.opts.prefix, index));
            let tmp = tmp_path_for(&path);
            if !path.exists() && !tmp.exists() {
                break;
            }
            remove(&path)?;
            remove(&tmp)?;
            index += 1;
        }
        let mut shards = Vec::with_capacity(self.done.len());
        let mut first = 0u64;
        for (i, s) in self.done.iter().enumerate() {
            shards.push(ManifestShard {
                file: shard_file_name(&self.opts.prefix, i),
                records: s.records,
                bytes: s.bytes,
                xxh3: format!("{:016x}", s.xxh3),
                first_record: first,
            });
            first += s.records;
        }
        let manifest = Manifest {
            format: MANIFEST_FORMAT.into(),
            version: 1,
            schema: self.schema.clone(),
            record_count: first,
            shards,
        };
        let path = self.dir.join(MANIFEST_NAME);
        let tmp = tmp_path_for(&path);
        std::fs::write(&tmp, manifest.to_json()).map_err(|e| ShardError::io(&tmp, e))?;
        if self.opts.fsync {
            std::fs::File::open(&tmp)
                .and_then(|f| f.sync_all())
                .map_err(|e| ShardError::io(&tmp, e))?;
        }
        std::fs::rename(&tmp, &path).map_err(|e| ShardError::io(&path, e))?;
        if self.opts.fsync {
            sync_dir(&self.dir)?;
        }
        Ok(manifest)
    }
}
