//! The single-file shard writer: streams records to `<path>.tmp` with bounded memory (only
//! the index and keys are kept), then appends index, key order, keys and footer, fsyncs and
//! renames into place (docs/FORMAT.md section 10). A durable writer streams the file with
//! direct I/O where the file system takes it, else asks the kernel to start writing it to disk
//! as it grows ([`crate::sink`]), so the final fsync has only the tail left.

use std::fs::File;
use std::path::{Path, PathBuf};

use crate::hash::Xxh3;

use crate::error::{Result, ShardError};
use crate::format::{align8, Footer, Header, FOOTER_LEN, INDEX_ENTRY_LEN};
use crate::reader::IndexEntry;
use crate::record::{encode, Encoded, OwnedRecord};
use crate::schema::{Limits, Schema};
use crate::sink::{Sink, Want};

/// What a finished shard looks like (the manifest entry's facts).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShardSummary {
    /// Final path of the shard.
    pub path: PathBuf,
    /// Number of records.
    pub records: u64,
    /// File length.
    pub bytes: u64,
    /// xxh3 of the whole file.
    pub xxh3: u64,
}

/// Writes one shard file.
pub struct ShardWriter {
    final_path: PathBuf,
    tmp_path: PathBuf,
    out: Option<Sink>,
    schema: Schema,
    limits: Limits,
    meta: Xxh3,
    whole: Xxh3,
    pos: u64,
    data_offset: u64,
    entries: Vec<IndexEntry>,
    keys: Vec<u8>,
    fsync: bool,
}

impl std::fmt::Debug for ShardWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShardWriter")
            .field("path", &self.final_path)
            .field("records", &self.entries.len())
            .finish()
    }
}

/// The temporary name a shard is written under before it is complete.
pub fn tmp_path_for(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// fsync a directory so that a rename inside it is durable.
pub(crate) fn sync_dir(dir: &Path) -> Result<()> {
    let d = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    File::open(d).and_then(|f| f.sync_all()).map_err(|e| ShardError::io(d, e))
}

impl ShardWriter {
    /// Start writing `path` (via `path.tmp`). `fsync` can be turned off only for tests.
    pub fn create(path: impl AsRef<Path>, schema: &Schema, limits: Limits) -> Result<Self> {
        Self::create_opts(path.as_ref(), schema, limits, true)
    }

    pub(crate) fn create_opts(
        path: &Path,
        schema: &Schema,
        limits: Limits,
        fsync: bool,
    ) -> Result<Self> {
        Self::create_with(path, schema, limits, fsync, Want::for_durable(fsync))
    }

    /// [`ShardWriter::create_opts`] with the way bytes reach the disk chosen by the caller.
    pub(crate) fn create_with(
        path: &Path,
        schema: &Schema,
        limits: Limits,
        fsync: bool,
        want: Want,
    ) -> Result<Self> {
        schema.validate()?;
        let tmp_path = tmp_path_for(path);
        let sink = Sink::create(&tmp_path, want)?;
        let json = schema.to_json();
        let header = Header::new(json.len() as u64);
        let mut w = ShardWriter {
            final_path: path.to_path_buf(),
            tmp_path,
            out: Some(sink),
            schema: schema.clone(),
            limits,
            meta: Xxh3::new(),
            whole: Xxh3::new(),
            pos: 0,
            data_offset: header.data_offset,
            entries: Vec::new(),
            keys: Vec::new(),
            fsync,
        };
        w.write(&header.encode(), true)?;
        w.write(&json, true)?;
        let pad = vec![0u8; (header.data_offset - w.pos) as usize];
        w.write(&pad, true)?;
        Ok(w)
    }

    fn write(&mut self, b: &[u8], meta: bool) -> Result<()> {
        let out = self.out.as_mut().ok_or_else(|| ShardError::Malformed {
            path: self.final_path.clone(),
            detail: "writer already finished".into(),
        })?;
        // In pieces of at most `sink::PIECE` bytes: each is hashed right after it was copied
        // out, while it is still in the core's cache (one read from memory instead of two).
        for piece in b.chunks(crate::sink::PIECE) {
            out.write_all(piece)?;
            self.whole.update(piece);
            if meta {
                self.meta.update(piece);
            }
        }
        self.pos += b.len() as u64;
        Ok(())
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.final_path
    }
    /// Records written so far.
    pub fn len(&self) -> u64 {
        self.entries.len() as u64
    }
    /// True before the first record.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
    /// Record bytes written so far.
    pub fn data_bytes(&self) -> u64 {
        self.pos - self.data_offset
    }

    /// Offset up to which early writeback was requested (0 when there is none).
    #[cfg(test)]
    pub(crate) fn writeback_queued(&self) -> u64 {
        self.out.as_ref().map_or(0, Sink::writeback_queued)
    }

    /// Whether the file is streamed with direct I/O.
    #[cfg(test)]
    pub(crate) fn is_direct(&self) -> bool {
        self.out.as_ref().is_some_and(Sink::is_direct)
    }

    /// Encode and append a record; returns its id in this shard.
    pub fn push(&mut self, rec: &OwnedRecord) -> Result<u64> {
        let enc = encode(&self.schema, rec, &self.limits)?;
        self.push_encoded(&rec.key, &enc, enc.xxh3())
    }

    pub(crate) fn push_encoded(&mut self, key: &str, enc: &Encoded<'_>, xxh3: u64) -> Result<u64> {
        if self.len() >= self.limits.max_records {
            return Err(ShardError::LimitExceeded {
                path: self.final_path.clone(),
                what: "record count",
                value: self.len() + 1,
                limit: self.limits.max_records,
            });
        }
        let entry = IndexEntry {
            offset: self.pos,
            length: enc.len(),
            xxh3,
            key_offset: self.keys.len() as u64,
            key_len: key.len() as u64,
        };
        for piece in enc.pieces() {
            self.write(piece, false)?;
        }
        self.keys.extend_from_slice(key.as_bytes());
        self.entries.push(entry);
        Ok(self.len() - 1)
    }

    /// Append a record given as its stored bytes (as read from a shard: the record's
    /// directory and payloads, `stored.len()` a multiple of 8) with its xxh3; used to copy
    /// records between shard sets without re-encoding them.
    pub(crate) fn push_stored(&mut self, key: &str, stored: &[u8], xxh3: u64) -> Result<u64> {
        if self.len() >= self.limits.max_records {
            return Err(ShardError::LimitExceeded {
                path: self.final_path.clone(),
                what: "record count",
                value: self.len() + 1,
                limit: self.limits.max_records,
            });
        }
        let entry = IndexEntry {
            offset: self.pos,
            length: stored.len() as u64,
            xxh3,
            key_offset: self.keys.len() as u64,
            key_len: key.len() as u64,
        };
        self.write(stored, false)?;
        self.keys.extend_from_slice(key.as_bytes());
        self.entries.push(entry);
        Ok(self.len() - 1)
    }

    /// Append the tables and footer, fsync, rename into place.
    pub fn finish(mut self) -> Result<ShardSummary> {
        let n = self.entries.len();
        let key_of =
            |e: &IndexEntry| &self.keys[e.key_offset as usize..(e.key_offset + e.key_len) as usize];
        let mut order: Vec<u64> = (0..n as u64).collect();
        order.sort_by(|&a, &b| {
            key_of(&self.entries[a as usize]).cmp(key_of(&self.entries[b as usize]))
        });
        for w in order.windows(2) {
            let k = key_of(&self.entries[w[0] as usize]);
            if k == key_of(&self.entries[w[1] as usize]) {
                let key = String::from_utf8_lossy(k).into_owned();
                return Err(ShardError::DuplicateKey { path: self.final_path.clone(), key });
            }
        }
        let index_offset = self.pos;
        let mut tables = Vec::with_capacity(n * (INDEX_ENTRY_LEN as usize + 8));
        for e in &self.entries {
            for v in [e.offset, e.length, e.xxh3, e.key_offset, e.key_len] {
                tables.extend_from_slice(&v.to_le_bytes());
            }
        }
        for id in &order {
            tables.extend_from_slice(&id.to_le_bytes());
        }
        let keys = std::mem::take(&mut self.keys);
        let keys_len = keys.len() as u64;
        let order_offset = index_offset + INDEX_ENTRY_LEN * n as u64;
        let keys_offset = order_offset + 8 * n as u64;
        self.write(&tables, true)?;
        self.write(&keys, true)?;
        let pad = vec![0u8; (align8(keys_len) - keys_len) as usize];
        self.write(&pad, true)?;
        let mut footer = Footer {
            record_count: n as u64,
            index_offset,
            order_offset,
            keys_offset,
            keys_len,
            file_len: self.pos + FOOTER_LEN,
            meta_xxh3: 0,
        };
        self.meta.update(&footer.encode()[..48]);
        footer.meta_xxh3 = self.meta.digest();
        self.write(&footer.encode(), false)?;
        let out = self.out.take().ok_or_else(|| ShardError::Malformed {
            path: self.final_path.clone(),
            detail: "writer already finished".into(),
        })?;
        let file = out.finish()?;
        if self.fsync {
            file.sync_all().map_err(|e| ShardError::io(&self.tmp_path, e))?;
        }
        drop(file);
        std::fs::rename(&self.tmp_path, &self.final_path)
            .map_err(|e| ShardError::io(&self.final_path, e))?;
        if self.fsync {
            sync_dir(self.final_path.parent().unwrap_or(Path::new(".")))?;
        }
        Ok(ShardSummary {
            path: self.final_path.clone(),
            records: n as u64,
            bytes: self.pos,
            xxh3: self.whole.digest(),
        })
    }
}

impl Drop for ShardWriter {
    fn drop(&mut self) {
        // An unfinished shard is never valid: remove its temporary file.
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp_path);
        }
    }
}
