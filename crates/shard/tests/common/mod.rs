//! Random schemas and schema-valid records for the property tests (shared by the test files).
#![allow(dead_code, clippy::unwrap_used)]

use geloc_shard::sample::splitmix64;
use geloc_shard::{Compression, DType, FieldSpec, FieldValue, OwnedRecord, Schema};

const DTYPES: [DType; 13] = [
    DType::U8,
    DType::I8,
    DType::U16,
    DType::I16,
    DType::U32,
    DType::I32,
    DType::U64,
    DType::I64,
    DType::F16,
    DType::F32,
    DType::F64,
    DType::Bytes,
    DType::Utf8,
];

/// A deterministic generator.
pub struct Rng(pub u64);
impl Rng {
    /// A value in `0..n` (0 when n is 0).
    pub fn next(&mut self, n: u64) -> u64 {
        self.0 = self.0.wrapping_add(1);
        splitmix64(self.0) % n.max(1)
    }
}

/// A schema of 1-5 fields of random dtypes, shapes and compression.
pub fn random_schema(rng: &mut Rng) -> Schema {
    let nf = 1 + rng.next(5) as usize;
    let fields = (0..nf)
        .map(|i| {
            let dtype = DTYPES[rng.next(13) as usize];
            let rank = if dtype.item_size().is_some() { rng.next(4) as usize } else { 0 };
            let shape =
                (0..rank).map(|_| (rng.next(2) == 0).then(|| 1 + rng.next(3) as u32)).collect();
            let compression = if rng.next(2) == 0 {
                Compression::None
            } else {
                Compression::Zstd(1 + rng.next(5) as i32)
            };
            FieldSpec { name: format!("f{i}.{}", dtype.name()), dtype, shape, compression }
        })
        .collect();
    Schema::new("prop", fields).unwrap()
}

/// A record valid for `schema`, keyed uniquely by `i`.
pub fn random_record(rng: &mut Rng, schema: &Schema, i: usize) -> OwnedRecord {
    let fields = schema
        .fields
        .iter()
        .map(|f| {
            let shape: Vec<u32> =
                f.shape.iter().map(|d| d.unwrap_or_else(|| rng.next(4) as u32)).collect();
            let n = match f.dtype.item_size() {
                Some(s) => s as usize * shape.iter().map(|&d| d as usize).product::<usize>(),
                None => rng.next(40) as usize,
            };
            let raw: Vec<u8> = if f.dtype == DType::Utf8 {
                (0..n)
                    .map(|_| ['a', 'é', '✓', '/'][rng.next(4) as usize])
                    .collect::<String>()
                    .into_bytes()
            } else if rng.next(3) == 0 {
                vec![7u8; n] // compressible
            } else {
                (0..n).map(|_| rng.next(256) as u8).collect()
            };
            FieldValue { shape, raw }
        })
        .collect();
    OwnedRecord { key: format!("{:x}/{i}", rng.next(1 << 20)), fields }
}
