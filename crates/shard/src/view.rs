//! Borrowed views of one record and its fields, as returned by the reader: field lookup by
//! name, raw payload slices, and decoding into typed vectors (decompressing with bounds).

use std::borrow::Cow;

use crate::error::{Result, ShardError};
use crate::reader::ShardReader;
use crate::record::{Element, FieldLoc, FieldValue, OwnedRecord};
use crate::schema::{Compression, DType, FieldSpec};

/// One checksum-verified record of a shard.
#[derive(Debug)]
pub struct Record<'a> {
    reader: &'a ShardReader,
    id: u64,
    key: &'a str,
    bytes: &'a [u8],
    locs: Vec<FieldLoc>,
}

impl<'a> Record<'a> {
    pub(crate) fn new(
        reader: &'a ShardReader,
        id: u64,
        key: &'a str,
        bytes: &'a [u8],
        locs: Vec<FieldLoc>,
    ) -> Self {
        Record { reader, id, key, bytes, locs }
    }
    /// Record id within its shard.
    pub fn id(&self) -> u64 {
        self.id
    }
    /// The record's key.
    pub fn key(&self) -> &'a str {
        self.key
    }
    /// The record's stored bytes (as covered by its checksum).
    pub fn stored_bytes(&self) -> &'a [u8] {
        self.bytes
    }
    /// Field number `i` in schema order.
    pub fn field_at(&self, i: usize) -> Result<FieldView<'a>> {
        let loc = self.locs.get(i).ok_or_else(|| ShardError::NoSuchField(format!("#{i}")))?;
        Ok(self.reader.field_view(self.id, self.bytes, i, loc))
    }
    /// The field called `name`.
    pub fn field(&self, name: &str) -> Result<FieldView<'a>> {
        self.field_at(self.reader.schema().field_index(name)?)
    }
    /// Number of fields.
    pub fn num_fields(&self) -> usize {
        self.locs.len()
    }
    /// Decode every field (decompressing) into an owned record.
    pub fn to_owned(&self) -> Result<OwnedRecord> {
        let mut fields = Vec::with_capacity(self.locs.len());
        for i in 0..self.locs.len() {
            let f = self.field_at(i)?;
            if f.spec().dtype == DType::Utf8 {
                f.utf8()?;
            }
            fields.push(FieldValue { shape: f.shape().to_vec(), raw: f.raw()?.into_owned() });
        }
        Ok(OwnedRecord { key: self.key.to_owned(), fields })
    }
}

/// One field of a record.
#[derive(Debug, Clone)]
pub struct FieldView<'a> {
    reader: &'a ShardReader,
    record: u64,
    spec: &'a FieldSpec,
    stored: &'a [u8],
    raw_len: u64,
    shape: Vec<u32>,
}

impl<'a> FieldView<'a> {
    pub(crate) fn new(
        reader: &'a ShardReader,
        record: u64,
        i: usize,
        bytes: &'a [u8],
        loc: &FieldLoc,
    ) -> Self {
        // `loc` was bounds-checked by `parse_record` against these very bytes.
        let stored = bytes.get(loc.start..loc.start + loc.stored_len).unwrap_or(&[]);
        let spec = &reader.schema().fields[i];
        FieldView { reader, record, spec, stored, raw_len: loc.raw_len, shape: loc.dims.clone() }
    }

    fn err(&self, detail: String) -> ShardError {
        ShardError::BadField {
            path: self.reader.path().to_path_buf(),
            record: self.record,
            field: self.spec.name.clone(),
            detail,
        }
    }

    /// The field's schema entry.
    pub fn spec(&self) -> &'a FieldSpec {
        self.spec
    }
    /// All dimensions of this value.
    pub fn shape(&self) -> &[u32] {
        &self.shape
    }
    /// Number of elements (numeric) or bytes (bytes, utf8).
    pub fn len(&self) -> u64 {
        match self.spec.dtype.item_size() {
            Some(s) => self.raw_len / s,
            None => self.raw_len,
        }
    }
    /// True when [`FieldView::len`] is 0.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Uncompressed byte length.
    pub fn raw_len(&self) -> u64 {
        self.raw_len
    }
    /// The payload as stored (compressed if the schema says so).
    pub fn stored(&self) -> &'a [u8] {
        self.stored
    }

    /// The uncompressed bytes: borrowed from the map when stored raw.
    pub fn raw(&self) -> Result<Cow<'a, [u8]>> {
        match self.spec.compression {
            Compression::None => Ok(Cow::Borrowed(self.stored)),
            Compression::Zstd(_) => {
                let limit = self.reader.limits().max_field_bytes;
                if self.raw_len > limit {
                    return Err(self.err(format!("raw length {} over limit {limit}", self.raw_len)));
                }
                let out = zstd::bulk::decompress(self.stored, self.raw_len as usize)
                    .map_err(|e| self.err(format!("zstd: {e}")))?;
                if out.len() as u64 != self.raw_len {
                    let d =
                        format!("decompressed to {} bytes, expected {}", out.len(), self.raw_len);
                    return Err(self.err(d));
                }
                Ok(Cow::Owned(out))
            }
        }
    }

    /// Decode a numeric field; `T` must match the schema dtype.
    pub fn to_vec<T: Element>(&self) -> Result<Vec<T>> {
        if self.spec.dtype != T::DTYPE {
            let d = format!("field is {}, asked for {}", self.spec.dtype.name(), T::DTYPE.name());
            return Err(self.err(d));
        }
        Ok(T::from_le(&self.raw()?))
    }

    /// The bytes of a `bytes` (or any) field, uncompressed.
    pub fn bytes(&self) -> Result<Cow<'a, [u8]>> {
        self.raw()
    }

    /// The text of a `utf8` field.
    pub fn utf8(&self) -> Result<Cow<'a, str>> {
        if self.spec.dtype != DType::Utf8 {
            return Err(self.err(format!("field is {}, not utf8", self.spec.dtype.name())));
        }
        match self.raw()? {
            Cow::Borrowed(b) => std::str::from_utf8(b)
                .map(Cow::Borrowed)
                .map_err(|_| self.err("not valid UTF-8".into())),
            Cow::Owned(v) => {
                String::from_utf8(v).map(Cow::Owned).map_err(|_| self.err("not valid UTF-8".into()))
            }
        }
    }
}
