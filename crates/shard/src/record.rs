//! Record values and their byte encoding (docs/FORMAT.md section 5): [`Element`] types,
//! [`OwnedRecord`], the [`RecordBuilder`], and the encoder/decoder of the record directory.

use std::borrow::Cow;
use std::path::PathBuf;

use crate::error::{Result, ShardError};
use crate::format::{align8, le_u32, le_u64};
use crate::schema::{Compression, DType, FieldSpec, Limits, Schema};

mod sealed {
    pub trait Sealed {}
}

/// A numeric element type that a field can hold, encoded little-endian.
pub trait Element: Copy + sealed::Sealed {
    /// The schema dtype of this element type.
    const DTYPE: DType;
    /// Append the little-endian bytes of `vals` to `out`.
    fn extend_le(vals: &[Self], out: &mut Vec<u8>);
    /// Decode little-endian bytes (length a multiple of the item size).
    fn from_le(bytes: &[u8]) -> Vec<Self>;
}

macro_rules! element {
    ($t:ty, $d:expr, $n:expr) => {
        impl sealed::Sealed for $t {}
        impl Element for $t {
            const DTYPE: DType = $d;
            fn extend_le(vals: &[Self], out: &mut Vec<u8>) {
                out.reserve(vals.len() * $n);
                for v in vals {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            fn from_le(bytes: &[u8]) -> Vec<Self> {
                bytes
                    .chunks_exact($n)
                    .map(|c| {
                        let mut a = [0u8; $n];
                        a.copy_from_slice(c);
                        <$t>::from_le_bytes(a)
                    })
                    .collect()
            }
        }
    };
}
element!(u8, DType::U8, 1);
element!(i8, DType::I8, 1);
element!(u16, DType::U16, 2);
element!(i16, DType::I16, 2);
element!(u32, DType::U32, 4);
element!(i32, DType::I32, 4);
element!(u64, DType::U64, 8);
element!(i64, DType::I64, 8);
element!(half::f16, DType::F16, 2);
element!(f32, DType::F32, 4);
element!(f64, DType::F64, 8);

/// One field's decoded value: its dimensions and its raw little-endian bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldValue {
    /// All dimensions (fixed and variable), empty for scalars, bytes and utf8.
    pub shape: Vec<u32>,
    /// Uncompressed bytes.
    pub raw: Vec<u8>,
}

/// A record with owned, uncompressed field values in schema order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OwnedRecord {
    /// The record's key (unique within its shard, e.g. `dataset/scene/frame`).
    pub key: String,
    /// One value per schema field, in schema order.
    pub fields: Vec<FieldValue>,
}

/// A value set in a [`RecordBuilder`]: dimensions and raw bytes (owned or borrowed).
pub(crate) type BuilderValue<'a> = (Vec<u32>, Cow<'a, [u8]>);

/// Builds an [`OwnedRecord`] field by field with type and shape checks. Values are owned,
/// or borrowed for `'a` ([`RecordBuilder::raw_ref`]) when the record is encoded straight
/// from the builder ([`crate::RecordEncoder::encode_builder`]), so that a large value that
/// is compressed is never copied.
#[derive(Debug)]
pub struct RecordBuilder<'s, 'a> {
    schema: &'s Schema,
    key: String,
    fields: Vec<Option<BuilderValue<'a>>>,
}

fn builder_err(key: &str, field: &str, detail: String) -> ShardError {
    ShardError::BadField {
        path: PathBuf::from(format!("<record '{key}'>")),
        record: 0,
        field: field.to_owned(),
        detail,
    }
}

/// Check that `shape` and `raw_len` fit `spec` (FORMAT.md section 5 rules).
pub(crate) fn check_value(spec: &FieldSpec, shape: &[u32], raw_len: u64) -> Result<(), String> {
    if shape.len() != spec.rank() {
        return Err(format!("rank {} but the schema says {}", shape.len(), spec.rank()));
    }
    for (j, (d, s)) in shape.iter().zip(&spec.shape).enumerate() {
        if let Some(fixed) = s {
            if d != fixed {
                return Err(format!("dimension {j} is {d} but the schema fixes it to {fixed}"));
            }
        }
    }
    if let Some(item) = spec.dtype.item_size() {
        let want = shape.iter().try_fold(item, |acc, &d| acc.checked_mul(u64::from(d)));
        if want != Some(raw_len) {
            return Err(format!(
                "{raw_len} bytes but shape {shape:?} of {} needs {want:?}",
                spec.dtype.name()
            ));
        }
    }
    Ok(())
}

impl<'s, 'a> RecordBuilder<'s, 'a> {
    /// Start a record with the given key.
    pub fn new(schema: &'s Schema, key: impl Into<String>) -> Self {
        RecordBuilder { schema, key: key.into(), fields: vec![None; schema.fields.len()] }
    }

    /// Set a field from its raw little-endian bytes and shape.
    pub fn raw(&mut self, name: &str, shape: &[u32], raw: Vec<u8>) -> Result<&mut Self> {
        self.set(name, shape, Cow::Owned(raw))
    }

    /// Set a field from borrowed raw little-endian bytes and shape (copied by
    /// [`RecordBuilder::build`]; [`crate::RecordEncoder::encode_builder`] reads them in
    /// place and copies them only into an uncompressed payload).
    pub fn raw_ref(&mut self, name: &str, shape: &[u32], raw: &'a [u8]) -> Result<&mut Self> {
        self.set(name, shape, Cow::Borrowed(raw))
    }

    fn set(&mut self, name: &str, shape: &[u32], raw: Cow<'a, [u8]>) -> Result<&mut Self> {
        let i = self.schema.field_index(name)?;
        let spec = &self.schema.fields[i];
        check_value(spec, shape, raw.len() as u64).map_err(|d| builder_err(&self.key, name, d))?;
        if spec.dtype == DType::Utf8 && std::str::from_utf8(&raw).is_err() {
            return Err(builder_err(&self.key, name, "not valid UTF-8".into()));
        }
        self.fields[i] = Some((shape.to_vec(), raw));
        Ok(self)
    }

    /// Set a numeric array field (C order).
    pub fn array<T: Element>(
        &mut self,
        name: &str,
        shape: &[u32],
        data: &[T],
    ) -> Result<&mut Self> {
        let i = self.schema.field_index(name)?;
        let dt = self.schema.fields[i].dtype;
        if dt != T::DTYPE {
            let d = format!("field is {} but {} values were given", dt.name(), T::DTYPE.name());
            return Err(builder_err(&self.key, name, d));
        }
        let mut raw = Vec::new();
        T::extend_le(data, &mut raw);
        self.raw(name, shape, raw)
    }

    /// Set a `bytes` field.
    pub fn bytes(&mut self, name: &str, data: &[u8]) -> Result<&mut Self> {
        self.typed_blob(name, DType::Bytes, data)
    }

    /// Set a `utf8` field.
    pub fn utf8(&mut self, name: &str, text: &str) -> Result<&mut Self> {
        self.typed_blob(name, DType::Utf8, text.as_bytes())
    }

    fn typed_blob(&mut self, name: &str, want: DType, data: &[u8]) -> Result<&mut Self> {
        let i = self.schema.field_index(name)?;
        let dt = self.schema.fields[i].dtype;
        if dt != want {
            let d = format!("field is {} but {} was given", dt.name(), want.name());
            return Err(builder_err(&self.key, name, d));
        }
        self.raw(name, &[], data.to_vec())
    }

    /// Finish; every field must have been set.
    pub fn build(self) -> Result<OwnedRecord> {
        let (key, values) = self.into_values()?;
        let fields = values
            .into_iter()
            .map(|(shape, raw)| FieldValue { shape, raw: raw.into_owned() })
            .collect();
        Ok(OwnedRecord { key, fields })
    }

    /// The key and every field's (shape, value) in schema order; every field must be set.
    pub(crate) fn into_values(self) -> Result<(String, Vec<BuilderValue<'a>>)> {
        let mut fields = Vec::with_capacity(self.fields.len());
        for (spec, f) in self.schema.fields.iter().zip(self.fields) {
            fields.push(f.ok_or_else(|| builder_err(&self.key, &spec.name, "not set".into()))?);
        }
        Ok((self.key, fields))
    }
}

/// A record encoded as pieces (directory, then payloads), borrowing uncompressed payloads
/// from the record so that writers copy each byte once.
#[derive(Clone, PartialEq, Eq)]
pub(crate) struct Encoded<'r> {
    dir: Vec<u8>,
    payloads: Vec<std::borrow::Cow<'r, [u8]>>,
    len: u64,
}

const ZEROS: [u8; 8] = [0; 8];

impl<'r> Encoded<'r> {
    /// Directory, payloads (unpadded) and total length.
    pub(crate) fn into_parts(self) -> (Vec<u8>, Vec<std::borrow::Cow<'r, [u8]>>, u64) {
        (self.dir, self.payloads, self.len)
    }
    /// Reassemble from [`Encoded::into_parts`] output (payloads may be re-owned).
    pub(crate) fn from_parts(
        dir: Vec<u8>,
        payloads: Vec<std::borrow::Cow<'r, [u8]>>,
        len: u64,
    ) -> Self {
        Encoded { dir, payloads, len }
    }
    /// Total record length.
    pub fn len(&self) -> u64 {
        self.len
    }
    /// The record bytes in order: directory (padded), then each payload and its padding.
    pub fn pieces(&self) -> impl Iterator<Item = &[u8]> {
        std::iter::once(self.dir.as_slice()).chain(self.payloads.iter().flat_map(|p| {
            let pad = (align8(p.len() as u64) - p.len() as u64) as usize;
            [p.as_ref(), &ZEROS[..pad]]
        }))
    }
    /// xxh3 of the record bytes.
    pub fn xxh3(&self) -> u64 {
        let mut h = crate::hash::Xxh3::new();
        self.pieces().for_each(|p| h.update(p));
        h.digest()
    }
}

/// Encode `rec` per `schema` (directory, payloads, padding) after checking it.
pub(crate) fn encode<'r>(
    schema: &Schema,
    rec: &'r OwnedRecord,
    limits: &Limits,
) -> Result<Encoded<'r>> {
    let fields: Vec<(&[u32], &[u8])> =
        rec.fields.iter().map(|f| (f.shape.as_slice(), f.raw.as_slice())).collect();
    encode_fields(schema, &rec.key, &fields, limits)
}

/// Encode the record `key` with field values `(shape, raw bytes)` in schema order per
/// `schema` after checking them; uncompressed payloads borrow the values.
pub(crate) fn encode_fields<'r>(
    schema: &Schema,
    key: &str,
    fields: &[(&'r [u32], &'r [u8])],
    limits: &Limits,
) -> Result<Encoded<'r>> {
    let err = |field: &str, d: String| builder_err(key, field, d);
    if key.is_empty() || key.len() > crate::schema::MAX_KEY_BYTES {
        return Err(err("<key>", format!("key length {} not in 1..=4096", key.len())));
    }
    if fields.len() != schema.fields.len() {
        let d = format!("{} values for {} fields", fields.len(), schema.fields.len());
        return Err(err("<record>", d));
    }
    let mut payloads = Vec::with_capacity(fields.len());
    let mut dir = Vec::with_capacity(schema.directory_len() as usize);
    for (spec, &(shape, raw)) in schema.fields.iter().zip(fields) {
        check_value(spec, shape, raw.len() as u64).map_err(|d| err(&spec.name, d))?;
        if raw.len() as u64 > limits.max_field_bytes {
            return Err(err(&spec.name, format!("{} bytes exceed the field limit", raw.len())));
        }
        if spec.dtype == DType::Utf8 && std::str::from_utf8(raw).is_err() {
            return Err(err(&spec.name, "not valid UTF-8".into()));
        }
        let stored: Cow<'r, [u8]> = match spec.compression {
            Compression::None => Cow::Borrowed(raw),
            Compression::Zstd(level) => Cow::Owned(
                zstd_compress(raw, level).map_err(|e| err(&spec.name, format!("zstd: {e}")))?,
            ),
        };
        dir.extend_from_slice(&(stored.len() as u64).to_le_bytes());
        dir.extend_from_slice(&(raw.len() as u64).to_le_bytes());
        for d in shape {
            dir.extend_from_slice(&d.to_le_bytes());
        }
        payloads.push(stored);
    }
    dir.resize(schema.directory_len() as usize, 0);
    let len = dir.len() as u64 + payloads.iter().map(|p| align8(p.len() as u64)).sum::<u64>();
    if len > limits.max_record_bytes {
        return Err(err("<record>", format!("{len} bytes exceed the record limit")));
    }
    Ok(Encoded { dir, payloads, len })
}

/// The bytes of `zstd::bulk::compress(raw, level)`, through one compression context per
/// thread (kept between calls, re-made when the level changes): a fresh context costs a few
/// MB of allocation, page faults and table clearing per call, a reused one is reset for each
/// frame and gives the same bytes (zstd's output depends only on the data and the parameters;
/// tested). The frame of an empty value (e.g. the depth of a view without depth) is made once
/// per level and copied.
fn zstd_compress(raw: &[u8], level: i32) -> std::io::Result<Vec<u8>> {
    if !raw.is_empty() {
        return CCTX.with(|cell| {
            // (A re-entrant call cannot happen; if it did, it would use a fresh context.)
            let Ok(mut slot) = cell.try_borrow_mut() else {
                return zstd::bulk::compress(raw, level);
            };
            let ctx = match &mut *slot {
                Some((l, ctx)) if *l == level => ctx,
                other => &mut other.insert((level, zstd::bulk::Compressor::new(level)?)).1,
            };
            ctx.compress(raw)
        });
    }
    static EMPTY: std::sync::Mutex<Vec<(i32, Vec<u8>)>> = std::sync::Mutex::new(Vec::new());
    let mut frames = EMPTY.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, f)) = frames.iter().find(|(l, _)| *l == level) {
        return Ok(f.clone());
    }
    let f = zstd::bulk::compress(&[], level)?;
    frames.push((level, f.clone()));
    Ok(f)
}

thread_local! {
    /// This thread's zstd context and its level ([`zstd_compress`]).
    static CCTX: std::cell::RefCell<Option<(i32, zstd::bulk::Compressor<'static>)>> =
        const { std::cell::RefCell::new(None) };
}

/// Where one field lives inside a record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FieldLoc {
    pub start: usize,
    pub stored_len: usize,
    pub raw_len: u64,
    pub dims: Vec<u32>,
}

/// Parse and check a record's directory. Errors are `(field name, detail)`.
pub(crate) fn parse_record(
    schema: &Schema,
    rec: &[u8],
    limits: &Limits,
) -> Result<Vec<FieldLoc>, (String, String)> {
    let mut locs = Vec::with_capacity(schema.fields.len());
    let mut pos = 0u64;
    let mut payload = schema.directory_len();
    let short = |n: &str| (n.to_owned(), "record directory is cut off".to_owned());
    for spec in &schema.fields {
        let name = spec.name.as_str();
        let stored_len = le_u64(rec, pos).ok_or_else(|| short(name))?;
        let raw_len = le_u64(rec, pos + 8).ok_or_else(|| short(name))?;
        pos += 16;
        let mut dims = Vec::with_capacity(spec.rank());
        for _ in 0..spec.rank() {
            dims.push(le_u32(rec, pos).ok_or_else(|| short(name))?);
            pos += 4;
        }
        if raw_len > limits.max_field_bytes {
            let d =
                format!("raw length {raw_len} exceeds the field limit {}", limits.max_field_bytes);
            return Err((name.to_owned(), d));
        }
        check_value(spec, &dims, raw_len).map_err(|d| (name.to_owned(), d))?;
        if spec.compression == Compression::None && stored_len != raw_len {
            let d = format!("stored length {stored_len} != raw length {raw_len} (uncompressed)");
            return Err((name.to_owned(), d));
        }
        let end = payload.checked_add(stored_len).filter(|&e| e <= rec.len() as u64);
        let end = end.ok_or_else(|| (name.to_owned(), "payload runs past the record".into()))?;
        locs.push(FieldLoc {
            start: payload as usize,
            stored_len: stored_len as usize,
            raw_len,
            dims,
        });
        payload = align8(end);
    }
    if payload != rec.len() as u64 {
        let d = format!("record is {} bytes but its fields need {payload}", rec.len());
        return Err(("<record>".into(), d));
    }
    Ok(locs)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reused context gives the bytes of a fresh one, whatever it compressed before (large
    /// and small inputs, compressible and not, level changes in between).
    #[test]
    fn reused_context_gives_the_bytes_of_a_fresh_one() {
        let mut s = 0x9e37_79b9_7f4a_7c15_u64;
        let mut noise = move |n: usize| -> Vec<u8> {
            (0..n)
                .map(|_| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (s >> 56) as u8
                })
                .collect()
        };
        let depth: Vec<u8> =
            (0..300_000u32).flat_map(|i| ((i / 7) as f32 * 0.001).to_le_bytes()).collect();
        let inputs =
            [noise(2_000_000), depth.clone(), noise(17), b"ab".to_vec(), depth, noise(70_000)];
        for level in [3, 3, 1, 3, 9] {
            for raw in &inputs {
                let want = zstd::bulk::compress(raw, level).unwrap();
                assert_eq!(
                    zstd_compress(raw, level).unwrap(),
                    want,
                    "level {level}, {} B",
                    raw.len()
                );
            }
        }
    }

    #[test]
    fn empty_values_get_the_one_shot_frame_of_their_level() {
        for level in [3, 1, 3, 19, 1] {
            let want = zstd::bulk::compress(&[], level).unwrap();
            assert_eq!(zstd_compress(&[], level).unwrap(), want, "level {level}");
            assert_eq!(
                zstd_compress(b"ab", level).unwrap(),
                zstd::bulk::compress(b"ab", level).unwrap()
            );
        }
    }
}
