//! Property test: any schema-valid records written and read back are equal, by id, by key
//! and through batch reads in any order.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{random_record, random_schema, Rng};
use geloc_shard::{OwnedRecord, ReadOptions, ShardReader, ShardWriter};
use proptest::prelude::*;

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
