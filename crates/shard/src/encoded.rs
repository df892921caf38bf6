//! Records encoded outside the writer: a [`RecordEncoder`] turns an [`OwnedRecord`] into an
//! [`EncodedRecord`] (checks, zstd compression of the compressed fields, the record
//! directory, padding and the record's xxh3) on any thread, and
//! [`crate::ShardSetWriter::push_encoded`] appends it. The record bytes and their xxh3 do
//! not depend on where the record lands (docs/FORMAT.md section 5: a record holds no offsets),
//! so all of the encoding work is done here; the writer only assigns the offset, writes the
//! bytes and records the index entry. Pushing an encoded record gives the same file bytes as
//! [`crate::ShardSetWriter::push`] of the record.

use std::borrow::Cow;

use crate::error::{Result, ShardError};
use crate::record::{encode, encode_fields, Encoded, OwnedRecord, RecordBuilder};
use crate::schema::{Limits, Schema};

/// xxh3 of a schema's canonical JSON: identifies the schema an [`EncodedRecord`] was made for.
pub(crate) fn schema_fingerprint(schema: &Schema) -> u64 {
    crate::hash::xxh3_64(&schema.to_json())
}

/// Encodes records for one schema and one set of [`Limits`]; cheap to clone, `Send + Sync`,
/// so worker threads can each encode their records.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordEncoder {
    schema: Schema,
    limits: Limits,
    fingerprint: u64,
}

impl RecordEncoder {
    /// An encoder for `schema` (validated) whose records are checked against `limits`; push
    /// its records only to a writer with the same schema and limits
    /// (see [`crate::ShardSetWriter::encoder`]).
    pub fn new(schema: &Schema, limits: Limits) -> Result<Self> {
        schema.validate()?;
        Ok(RecordEncoder {
            schema: schema.clone(),
            limits,
            fingerprint: schema_fingerprint(schema),
        })
    }

    /// The schema records are encoded for.
    pub fn schema(&self) -> &Schema {
        &self.schema
    }

    /// The limits records are checked against.
    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// Check and encode `rec`, taking ownership so that uncompressed payloads are moved, not
    /// copied. Fails as [`crate::ShardSetWriter::push`] would fail on the same record.
    pub fn encode(&self, rec: OwnedRecord) -> Result<EncodedRecord> {
        // Compressed payloads are owned by the encoding; uncompressed ones borrow `rec` and
        // are then moved out of it.
        let (dir, len, compressed) = {
            let enc = encode(&self.schema, &rec, &self.limits)?;
            let (dir, payloads, len) = enc.into_parts();
            (dir, len, owned_compressed(payloads))
        };
        let payloads = compressed
            .into_iter()
            .zip(rec.fields)
            .map(|(c, f)| Cow::Owned(c.unwrap_or(f.raw)))
            .collect();
        Ok(self.finish(rec.key, Encoded::from_parts(dir, payloads, len)))
    }

    /// Check and encode the record of `builder` (built for this encoder's schema) without
    /// building an [`OwnedRecord`]: values set with [`RecordBuilder::raw_ref`] are read in
    /// place (a compressed field's value is never copied), owned values are moved. The same
    /// bytes as [`RecordEncoder::encode`] of `builder.build()`.
    pub fn encode_builder(&self, builder: RecordBuilder<'_, '_>) -> Result<EncodedRecord> {
        let (key, values) = builder.into_values()?;
        let (dir, len, compressed) = {
            let refs: Vec<(&[u32], &[u8])> =
                values.iter().map(|(shape, raw)| (shape.as_slice(), raw.as_ref())).collect();
            let enc = encode_fields(&self.schema, &key, &refs, &self.limits)?;
            let (dir, payloads, len) = enc.into_parts();
            (dir, len, owned_compressed(payloads))
        };
        let payloads = compressed
            .into_iter()
            .zip(values)
            .map(|(c, (_, raw))| Cow::Owned(c.unwrap_or_else(|| raw.into_owned())))
            .collect();
        Ok(self.finish(key, Encoded::from_parts(dir, payloads, len)))
    }

    fn finish(&self, key: String, enc: Encoded<'static>) -> EncodedRecord {
        let xxh3 = enc.xxh3();
        EncodedRecord { key, enc, xxh3, fingerprint: self.fingerprint, limits: self.limits }
    }
}

/// The compressed payloads (owned by the encoding), each shrunk to its bytes (zstd's output
/// buffer has the compress bound's capacity; an encoded record may wait in a queue); `None`
/// for the uncompressed ones (borrowed from the record).
fn owned_compressed(payloads: Vec<Cow<'_, [u8]>>) -> Vec<Option<Vec<u8>>> {
    payloads
        .into_iter()
        .map(|p| match p {
            Cow::Owned(mut v) => {
                v.shrink_to_fit();
                Some(v)
            }
            Cow::Borrowed(_) => None,
        })
        .collect()
}

/// A record in its stored form (directory, payloads, padding) with its xxh3, ready for
/// [`crate::ShardSetWriter::push_encoded`].
#[derive(Clone, PartialEq, Eq)]
pub struct EncodedRecord {
    key: String,
    enc: Encoded<'static>,
    xxh3: u64,
    fingerprint: u64,
    limits: Limits,
}

impl std::fmt::Debug for EncodedRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EncodedRecord")
            .field("key", &self.key)
            .field("len", &self.enc.len())
            .field("xxh3", &format_args!("{:016x}", self.xxh3))
            .finish()
    }
}

impl EncodedRecord {
    /// The record's key.
    pub fn key(&self) -> &str {
        &self.key
    }
    /// Stored length in bytes (a multiple of 8).
    pub fn len(&self) -> u64 {
        self.enc.len()
    }
    /// True for a record of no bytes (never: the directory is at least 8 bytes).
    pub fn is_empty(&self) -> bool {
        self.enc.len() == 0
    }
    /// xxh3 of the stored bytes (the index entry's checksum).
    pub fn xxh3(&self) -> u64 {
        self.xxh3
    }
    /// The stored bytes, concatenated (for tests and tools; writers use the pieces).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.enc.len() as usize);
        self.enc.pieces().for_each(|p| out.extend_from_slice(p));
        out
    }
    pub(crate) fn encoded(&self) -> &Encoded<'static> {
        &self.enc
    }
    /// Check that this record was encoded for `fingerprint`'s schema and `limits`.
    pub(crate) fn check_for(
        &self,
        fingerprint: u64,
        limits: &Limits,
        dir: &std::path::Path,
    ) -> Result<()> {
        if self.fingerprint != fingerprint || self.limits != *limits {
            let detail = format!(
                "record '{}' was encoded for another schema or other limits than this writer's",
                self.key
            );
            return Err(ShardError::Malformed { path: dir.to_path_buf(), detail });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{demo_record, demo_schema};

    #[test]
    fn encoding_from_a_builder_with_borrowed_values_gives_the_same_record() {
        let schema = demo_schema();
        let enc = RecordEncoder::new(&schema, Limits::default()).unwrap();
        for i in 0..20 {
            let rec = demo_record(&schema, i, 100 + i as usize * 37).unwrap();
            let want = enc.encode(rec.clone()).unwrap();
            // Every field borrowed, then every field owned.
            let mut b = RecordBuilder::new(&schema, rec.key.clone());
            for (spec, f) in schema.fields.iter().zip(&rec.fields) {
                b.raw_ref(&spec.name, &f.shape, &f.raw).unwrap();
            }
            assert_eq!(enc.encode_builder(b).unwrap(), want, "record {i}, borrowed");
            let mut b = RecordBuilder::new(&schema, rec.key.clone());
            for (spec, f) in schema.fields.iter().zip(&rec.fields) {
                b.raw(&spec.name, &f.shape, f.raw.clone()).unwrap();
            }
            assert_eq!(enc.encode_builder(b).unwrap().to_bytes(), want.to_bytes());
        }
        // Checks still apply: a missing field, a value of the wrong size.
        let rec = demo_record(&schema, 3, 10).unwrap();
        let mut b = RecordBuilder::new(&schema, rec.key.clone());
        b.raw_ref("rgb", &[], &rec.fields[0].raw).unwrap();
        assert!(enc.encode_builder(b).is_err());
        let mut b = RecordBuilder::new(&schema, "k");
        assert!(b.raw_ref("depth", &[2, 2], &[0u8; 15]).is_err());
    }
}
