//! The memory-mapped shard reader: open-time validation of header, footer, metadata digest,
//! index and key tables (docs/FORMAT.md section 8), O(1) record access by id, key lookup,
//! batch reads sorted by offset, and the checksum verification policy.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::hash::{xxh3_64, Xxh3};

use crate::error::{Result, ShardError};
use crate::format::{self, align64, align8, le_u16, le_u32, le_u64, Footer, Header};
use crate::record::{parse_record, FieldLoc, OwnedRecord};
use crate::schema::{Limits, Schema};
use crate::view::{FieldView, Record};

/// What to do when a record's checksum does not match in [`ShardReader::read_batch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VerifyPolicy {
    /// Fail the whole read with [`ShardError::ChecksumMismatch`].
    #[default]
    Error,
    /// Leave the record out, report its id and add it to [`ShardReader::skipped_count`].
    SkipAndCount,
}

/// Options for opening a shard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReadOptions {
    /// Bounds on declared lengths.
    pub limits: Limits,
    /// Checksum policy for batch reads.
    pub policy: VerifyPolicy,
}

/// One entry of the index (FORMAT.md section 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexEntry {
    /// Absolute offset of the record.
    pub offset: u64,
    /// Record length in bytes.
    pub length: u64,
    /// xxh3 of the record bytes.
    pub xxh3: u64,
    /// Key offset relative to the key section.
    pub key_offset: u64,
    /// Key length.
    pub key_len: u64,
}

/// The result of [`ShardReader::read_batch`].
#[derive(Debug)]
pub struct Batch<'a> {
    /// One entry per requested id, in request order; `None` for skipped corrupt records.
    pub records: Vec<Option<Record<'a>>>,
    /// Ids skipped because of a checksum mismatch (only under `SkipAndCount`).
    pub skipped: Vec<u64>,
}

/// Result of verifying every record of a shard.
#[derive(Debug)]
pub struct VerifyReport {
    /// Number of records checked.
    pub records: u64,
    /// Each bad record id with its error.
    pub bad: Vec<(u64, ShardError)>,
}

enum Storage {
    Mmap(memmap2::Mmap),
    Owned(Vec<u8>),
}

impl Storage {
    fn bytes(&self) -> &[u8] {
        match self {
            Storage::Mmap(m) => m,
            Storage::Owned(v) => v,
        }
    }
}

/// A validated, read-only shard.
pub struct ShardReader {
    path: PathBuf,
    storage: Storage,
    header: Header,
    footer: Footer,
    schema: Schema,
    opts: ReadOptions,
    skipped: AtomicU64,
}

impl std::fmt::Debug for ShardReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShardReader")
            .field("path", &self.path)
            .field("footer", &self.footer)
            .finish()
    }
}

#[allow(unsafe_code)]
fn map_file(file: &std::fs::File) -> std::io::Result<memmap2::Mmap> {
    // SAFETY: shard files are immutable once renamed into place (FORMAT.md section 10); the
    // mapping is read-only. Another process truncating the file under us is outside the
    // contract (as for every mmap reader), and all reads go through bounds-checked slices.
    unsafe { memmap2::Mmap::map(file) }
}

impl ShardReader {
    /// Open and validate a shard file with default options.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path, ReadOptions::default())
    }

    /// Open and validate a shard file.
    pub fn open_with(path: impl AsRef<Path>, opts: ReadOptions) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::open(&path).map_err(|e| ShardError::io(&path, e))?;
        let len = file.metadata().map_err(|e| ShardError::io(&path, e))?.len();
        let storage = if len == 0 {
            Storage::Owned(Vec::new())
        } else {
            Storage::Mmap(map_file(&file).map_err(|e| ShardError::io(&path, e))?)
        };
        Self::validate(path, storage, opts)
    }

    /// Validate shard bytes held in memory (`path` is only used in messages).
    pub fn from_bytes(bytes: Vec<u8>, path: impl Into<PathBuf>, opts: ReadOptions) -> Result<Self> {
        Self::validate(path.into(), Storage::Owned(bytes), opts)
    }

    fn validate(path: PathBuf, storage: Storage, opts: ReadOptions) -> Result<Self> {
        let (header, footer, schema) = check_layout(&path, storage.bytes(), &opts.limits)?;
        let r =
            ShardReader { path, storage, header, footer, schema, opts, skipped: AtomicU64::new(0) };
        r.check_tables()?;
        Ok(r)
    }

    fn bytes(&self) -> &[u8] {
        self.storage.bytes()
    }

    fn malformed(&self, detail: String) -> ShardError {
        ShardError::Malformed { path: self.path.clone(), detail }
    }

    /// Index, key and order checks (FORMAT.md section 6).
    fn check_tables(&self) -> Result<()> {
        let n = self.footer.record_count;
        let mut next_off = self.header.data_offset;
        let mut next_key = 0u64;
        for id in 0..n {
            let e = self.entry(id)?;
            if e.offset != next_off || e.length % 8 != 0 || e.length == 0 {
                return Err(self.malformed(format!("index entry {id}: records are not contiguous")));
            }
            if e.length > self.opts.limits.max_record_bytes {
                return Err(ShardError::LimitExceeded {
                    path: self.path.clone(),
                    what: "record length",
                    value: e.length,
                    limit: self.opts.limits.max_record_bytes,
                });
            }
            if e.key_offset != next_key || e.key_len == 0 || e.key_len > 4096 {
                return Err(self.malformed(format!("index entry {id}: bad key offset/length")));
            }
            next_off = e.offset.saturating_add(e.length);
            next_key = e.key_offset + e.key_len;
            self.key(id)?;
        }
        if next_off != self.footer.index_offset || next_key != self.footer.keys_len {
            return Err(self.malformed("records or keys do not fill their sections".into()));
        }
        let mut seen = vec![false; n as usize];
        let mut prev: Option<&str> = None;
        for i in 0..n {
            let id = self.order_at(i).filter(|&id| id < n);
            let id =
                id.ok_or_else(|| self.malformed(format!("key order entry {i} out of range")))?;
            if std::mem::replace(&mut seen[id as usize], true) {
                return Err(self.malformed(format!("key order lists record {id} twice")));
            }
            let k = self.key(id)?;
            if let Some(p) = prev {
                if p.as_bytes() >= k.as_bytes() {
                    return Err(self.malformed(format!("keys not strictly sorted at '{k}'")));
                }
            }
            prev = Some(k);
        }
        Ok(())
    }

    fn order_at(&self, i: u64) -> Option<u64> {
        le_u64(self.bytes(), self.footer.order_offset.checked_add(i.checked_mul(8)?)?)
    }

    /// The shard's path (or the name given to [`ShardReader::from_bytes`]).
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The schema.
    pub fn schema(&self) -> &Schema {
        &self.schema
    }
    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }
    /// The footer.
    pub fn footer(&self) -> &Footer {
        &self.footer
    }
    /// Number of records.
    pub fn len(&self) -> u64 {
        self.footer.record_count
    }
    /// True when the shard has no records.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Records skipped so far under [`VerifyPolicy::SkipAndCount`].
    pub fn skipped_count(&self) -> u64 {
        self.skipped.load(Ordering::Relaxed)
    }
    /// xxh3 of the whole file (the manifest's per-shard digest).
    pub fn file_xxh3(&self) -> u64 {
        let mut h = Xxh3::new();
        for chunk in self.bytes().chunks(1 << 20) {
            h.update(chunk);
        }
        h.digest()
    }

    /// Index entry of record `id`.
    pub fn entry(&self, id: u64) -> Result<IndexEntry> {
        let n = self.footer.record_count;
        if id >= n {
            return Err(ShardError::OutOfRange { path: self.path.clone(), id, count: n });
        }
        let base = self.footer.index_offset + id * format::INDEX_ENTRY_LEN;
        let b = self.bytes();
        let get =
            |k: u64| le_u64(b, base + 8 * k).ok_or_else(|| self.malformed("index cut".into()));
        Ok(IndexEntry {
            offset: get(0)?,
            length: get(1)?,
            xxh3: get(2)?,
            key_offset: get(3)?,
            key_len: get(4)?,
        })
    }

    /// Key of record `id`.
    pub fn key(&self, id: u64) -> Result<&str> {
        let e = self.entry(id)?;
        let start = self.footer.keys_offset.checked_add(e.key_offset);
        let b = start.and_then(|s| format::slice(self.bytes(), s, e.key_len));
        let b = b.ok_or_else(|| self.malformed(format!("key of record {id} out of bounds")))?;
        std::str::from_utf8(b)
            .map_err(|_| self.malformed(format!("key of record {id} is not UTF-8")))
    }

    /// Id of the record with exactly this key (binary search over the key order table).
    pub fn find_key(&self, key: &str) -> Option<u64> {
        let (mut lo, mut hi) = (0u64, self.len());
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            let id = self.order_at(mid)?;
            match self.key(id).ok()?.as_bytes().cmp(key.as_bytes()) {
                std::cmp::Ordering::Less => lo = mid + 1,
                std::cmp::Ordering::Greater => hi = mid,
                std::cmp::Ordering::Equal => return Some(id),
            }
        }
        None
    }

    /// The record's bytes after checking its checksum.
    fn verified_bytes(&self, id: u64) -> Result<(IndexEntry, &[u8])> {
        let e = self.entry(id)?;
        let b = format::slice(self.bytes(), e.offset, e.length)
            .ok_or_else(|| self.malformed(format!("record {id} out of bounds")))?;
        if xxh3_64(b) != e.xxh3 {
            return Err(ShardError::ChecksumMismatch { shard: self.path.clone(), record: id });
        }
        Ok((e, b))
    }

    /// Record `id`, checksum verified (a mismatch is an error whatever the policy).
    pub fn get(&self, id: u64) -> Result<Record<'_>> {
        let (_, bytes) = self.verified_bytes(id)?;
        let locs =
            parse_record(&self.schema, bytes, &self.opts.limits).map_err(|(field, detail)| {
                ShardError::BadField { path: self.path.clone(), record: id, field, detail }
            })?;
        let key = self.key(id)?;
        Ok(Record::new(self, id, key, bytes, locs))
    }

    /// The record with this key, if any.
    pub fn get_by_key(&self, key: &str) -> Result<Option<Record<'_>>> {
        self.find_key(key).map(|id| self.get(id)).transpose()
    }

    /// Read many records, visiting them in file order; results come back in request order.
    pub fn read_batch(&self, ids: &[u64]) -> Result<Batch<'_>> {
        let mut order: Vec<usize> = (0..ids.len()).collect();
        order.sort_by_key(|&i| ids[i]);
        let mut records: Vec<Option<Record<'_>>> = (0..ids.len()).map(|_| None).collect();
        let mut skipped = Vec::new();
        for i in order {
            match self.get(ids[i]) {
                Ok(r) => records[i] = Some(r),
                Err(ShardError::ChecksumMismatch { record, .. })
                    if self.opts.policy == VerifyPolicy::SkipAndCount =>
                {
                    skipped.push(record);
                    self.skipped.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => return Err(e),
            }
        }
        Ok(Batch { records, skipped })
    }

    /// Check every record's checksum and structure, and decode every field.
    pub fn verify_all(&self) -> VerifyReport {
        let mut bad = Vec::new();
        for id in 0..self.len() {
            let r = self.get(id).and_then(|r| r.to_owned().map(|_| ()));
            if let Err(e) = r {
                bad.push((id, e));
            }
        }
        VerifyReport { records: self.len(), bad }
    }

    pub(crate) fn limits(&self) -> &Limits {
        &self.opts.limits
    }

    pub(crate) fn field_view<'a>(
        &'a self,
        id: u64,
        bytes: &'a [u8],
        i: usize,
        loc: &FieldLoc,
    ) -> FieldView<'a> {
        FieldView::new(self, id, i, bytes, loc)
    }

    /// Read record `id` into an owned value.
    pub fn get_owned(&self, id: u64) -> Result<OwnedRecord> {
        self.get(id)?.to_owned()
    }
}

/// Header, footer and digest checks, in the order of FORMAT.md section 8.
fn check_layout(path: &Path, b: &[u8], limits: &Limits) -> Result<(Header, Footer, Schema)> {
    let p = || path.to_path_buf();
    let len = b.len() as u64;
    let trunc = |detail: String| ShardError::Truncated { path: path.to_path_buf(), detail };
    let malformed = |detail: String| ShardError::Malformed { path: path.to_path_buf(), detail };
    if len < format::HEADER_LEN {
        return if format::MAGIC.starts_with(b) || b.starts_with(format::MAGIC) {
            Err(trunc(format!("{len} bytes, shorter than the 64-byte header")))
        } else {
            Err(ShardError::NotAShard { path: p() })
        };
    }
    if &b[0..8] != format::MAGIC {
        return Err(ShardError::NotAShard { path: p() });
    }
    let major = le_u16(b, 8).unwrap_or(0);
    let minor = le_u16(b, 10).unwrap_or(0);
    if major != format::MAJOR {
        return Err(ShardError::UnsupportedVersion { path: p(), major, minor });
    }
    if le_u64(b, 56) != Some(xxh3_64(&b[0..56])) {
        return Err(ShardError::MetadataChecksumMismatch { path: p(), section: "header" });
    }
    let flags = le_u64(b, 16).unwrap_or(0);
    if flags != 0 {
        return Err(ShardError::UnsupportedFlags { path: p(), flags });
    }
    let schema_len = le_u64(b, 32).unwrap_or(u64::MAX);
    if schema_len > limits.max_schema_bytes {
        let (what, limit) = ("schema length", limits.max_schema_bytes);
        return Err(ShardError::LimitExceeded { path: p(), what, value: schema_len, limit });
    }
    let header = Header::new(schema_len);
    let ok = le_u32(b, 12) == Some(64)
        && le_u64(b, 24) == Some(64)
        && le_u64(b, 40) == Some(header.data_offset);
    if !ok {
        return Err(malformed("header fields inconsistent".into()));
    }
    let header = Header { minor, ..header };
    if len < header.data_offset + format::FOOTER_LEN {
        return Err(trunc(format!("{len} bytes, too short for schema and footer")));
    }
    let fb = &b[(len - format::FOOTER_LEN) as usize..];
    if &fb[56..64] != format::END_MAGIC {
        return Err(trunc("no footer at the end of the file".into()));
    }
    let f = Footer::decode(fb).ok_or_else(|| trunc("footer cut".into()))?;
    if f.file_len != len {
        return Err(trunc(format!("footer says {} bytes, file has {len}", f.file_len)));
    }
    let consistent = f.index_offset >= header.data_offset
        && f.index_offset % 8 == 0
        && f.record_count
            .checked_mul(format::INDEX_ENTRY_LEN)
            .and_then(|x| x.checked_add(f.index_offset))
            == Some(f.order_offset)
        && f.record_count.checked_mul(8).and_then(|x| x.checked_add(f.order_offset))
            == Some(f.keys_offset)
        && f.keys_offset.checked_add(align8(f.keys_len)).and_then(|x| x.checked_add(64))
            == Some(len);
    if !consistent {
        return Err(malformed("footer offsets inconsistent".into()));
    }
    let mut h = Xxh3::new();
    h.update(&b[..header.data_offset as usize]);
    h.update(&b[f.index_offset as usize..(len - 16) as usize]);
    if h.digest() != f.meta_xxh3 {
        return Err(ShardError::MetadataChecksumMismatch { path: p(), section: "metadata" });
    }
    if f.record_count > limits.max_records {
        let (what, limit) = ("record count", limits.max_records);
        return Err(ShardError::LimitExceeded { path: p(), what, value: f.record_count, limit });
    }
    if f.keys_len > limits.max_keys_bytes {
        let (what, limit) = ("key bytes", limits.max_keys_bytes);
        return Err(ShardError::LimitExceeded { path: p(), what, value: f.keys_len, limit });
    }
    let sj = &b[64..(64 + schema_len) as usize];
    let schema: Schema =
        serde_json::from_slice(sj).map_err(|e| malformed(format!("schema JSON: {e}")))?;
    schema.validate().map_err(|e| malformed(e.to_string()))?;
    if b[(64 + schema_len) as usize..header.data_offset as usize].iter().any(|&x| x != 0) {
        return Err(malformed("nonzero schema padding".into()));
    }
    debug_assert_eq!(align64(64 + schema_len), header.data_offset);
    Ok((header, f, schema))
}

impl ShardReader {
    /// The smallest key in the shard.
    pub fn first_key(&self) -> Option<&str> {
        self.key(self.order_at(0)?).ok()
    }
    /// The largest key in the shard.
    pub fn last_key(&self) -> Option<&str> {
        self.key(self.order_at(self.len().checked_sub(1)?)?).ok()
    }
}
