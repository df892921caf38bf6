//! Property test: any schema-valid records written and read back are equal, by id, by key
//! and through batch reads in any order.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use geloc_shard::sample::splitmix64;
use geloc_shard::{
    Compression, DType, FieldSpec, FieldValue, OwnedRecord, ReadOptions, Schema, ShardReader,
    ShardWriter,
};
use proptest::prelude::*;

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

struct Rng(u64);
impl Rng {
    fn next(&mut self, n: u64) -> u64 {
        self.0 = self.0.wrapping_add(1);
        splitmix64(self.0) % n.max(1)
    }
}

fn random_schema(rng: &mut Rng) -> Schema {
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

fn random_record(rng: &mut Rng, schema: &Schema, i: usize) -> OwnedRecord {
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

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn write_read_round_trip(seed in any::<u64>(), nrec in 0usize..10) {
        let mut rng = Rng(seed);
        let schema = random_schema(&mut rng);
        let recs: Vec<OwnedRecord> = (0..nrec).map(|i| random_record(&mut rng, &schema, i)).collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.gshd");
        let mut w = ShardWriter::create(&path, &schema, Default::default()).unwrap();
        for r in &recs {
            w.push(r).unwrap();
        }
        let summary = w.finish().unwrap();
        let r = ShardReader::open(&path).unwrap();
        prop_assert_eq!(r.schema(), &schema);
        prop_assert_eq!(r.len(), nrec as u64);
        prop_assert_eq!(summary.bytes, std::fs::metadata(&path).unwrap().len());
        prop_assert_eq!(summary.xxh3, r.file_xxh3());
        for (id, want) in recs.iter().enumerate() {
            prop_assert_eq!(&r.get_owned(id as u64).unwrap(), want);
            prop_assert_eq!(r.find_key(&want.key), Some(id as u64));
        }
        let mut ids: Vec<u64> = (0..nrec as u64).rev().collect();
        ids.extend(0..nrec as u64);
        let batch = r.read_batch(&ids).unwrap();
        prop_assert!(batch.skipped.is_empty());
        for (want_id, got) in ids.iter().zip(&batch.records) {
            let got = got.as_ref().unwrap();
            prop_assert_eq!(got.id(), *want_id);
            prop_assert_eq!(&got.to_owned().unwrap(), &recs[*want_id as usize]);
        }
        let mem = ShardReader::from_bytes(std::fs::read(&path).unwrap(), "mem", ReadOptions::default()).unwrap();
        prop_assert_eq!(mem.len(), r.len());
    }
}

#[test]
fn typed_accessors_check_dtype_and_shape() {
    let schema = geloc_shard::sample::demo_schema();
    let rec = geloc_shard::sample::demo_record(&schema, 5, 64).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.gshd");
    let mut w = ShardWriter::create(&path, &schema, Default::default()).unwrap();
    w.push(&rec).unwrap();
    w.finish().unwrap();
    let r = ShardReader::open(&path).unwrap();
    let got = r.get(0).unwrap();
    let depth = got.field("depth").unwrap();
    let (h, w) = (depth.shape()[0], depth.shape()[1]);
    assert_eq!(depth.to_vec::<f32>().unwrap().len(), (h * w) as usize);
    assert!(depth.to_vec::<f64>().is_err(), "dtype mismatch must be an error");
    assert_eq!(got.field("ids").unwrap().to_vec::<i64>().unwrap(), vec![5, -6]);
    assert_eq!(got.field("small").unwrap().to_vec::<i8>().unwrap(), vec![-128, 0, 127]);
    assert_eq!(got.field("name").unwrap().utf8().unwrap(), "frame 5 ✓ ü");
    assert!(got.field("nope").is_err());
    let pts = got.field("pts").unwrap();
    assert_eq!(pts.shape(), &[h, w, 3]);
    assert_eq!(pts.to_vec::<half::f16>().unwrap().len(), (h * w * 3) as usize);
    // The builder refuses wrong shapes and dtypes.
    let mut b = geloc_shard::RecordBuilder::new(&schema, "x");
    assert!(b.array("K", &[3], &[1.0f64, 2.0, 3.0]).is_err());
    assert!(b.array("K", &[4], &[1.0f32, 2.0, 3.0, 4.0]).is_err());
    assert!(b.array("depth", &[2, 2], &[1.0f32; 3]).is_err());
    assert!(b.build().is_err(), "unset fields must be an error");
}
