//! Encoding outside the writer: records pushed as [`EncodedRecord`]s (encoded on other
//! threads) give shard sets byte-identical to [`ShardSetWriter::push`], for the demo records
//! with rollover and for random schemas and records; mismatched encoders are refused.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{random_record, random_schema, Rng};
use geloc_shard::sample::{demo_record, demo_schema};
use geloc_shard::{
    EncodedRecord, Limits, OwnedRecord, RecordEncoder, Schema, SetOptions, ShardReader,
    ShardSetWriter,
};
use proptest::prelude::*;

fn opts(target: u64) -> SetOptions {
    SetOptions {
        prefix: "e".into(),
        target_shard_bytes: target,
        fsync: false,
        ..SetOptions::default()
    }
}

fn dir_bytes(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect()
}

fn via_push(dir: &Path, schema: &Schema, o: SetOptions, recs: &[OwnedRecord]) {
    let mut w = ShardSetWriter::create(dir, schema, o).unwrap();
    for r in recs {
        w.push(r).unwrap();
    }
    w.finish().unwrap();
}

/// Encode on two worker threads (interleaved), then push in the original order.
fn via_encoded(dir: &Path, schema: &Schema, o: SetOptions, recs: &[OwnedRecord]) {
    let mut w = ShardSetWriter::create(dir, schema, o).unwrap();
    let enc = w.encoder().unwrap();
    let encoded: Vec<(usize, EncodedRecord)> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..2)
            .map(|t| {
                let enc = enc.clone();
                s.spawn(move || {
                    recs.iter()
                        .enumerate()
                        .filter(|(i, _)| i % 2 == t)
                        .map(|(i, r)| (i, enc.encode(r.clone()).unwrap()))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut all: Vec<_> = hs.into_iter().flat_map(|h| h.join().unwrap()).collect();
        all.sort_by_key(|(i, _)| *i);
        all
    });
    for (_, e) in &encoded {
        w.push_encoded(e).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn encoded_records_give_identical_shard_sets_with_rollover() {
    let schema = demo_schema();
    let recs: Vec<OwnedRecord> = (0..40).map(|i| demo_record(&schema, i, 300).unwrap()).collect();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    via_push(a.path(), &schema, opts(6000), &recs);
    via_encoded(b.path(), &schema, opts(6000), &recs);
    let (da, db) = (dir_bytes(a.path()), dir_bytes(b.path()));
    assert!(da.len() >= 4, "40 records of ~1 KB at 6000 B per shard roll over: {}", da.len());
    assert_eq!(da.keys().collect::<Vec<_>>(), db.keys().collect::<Vec<_>>());
    for (name, bytes) in &da {
        assert!(bytes == &db[name], "{name} differs");
    }
}

#[test]
fn encoded_record_bytes_are_the_stored_record() {
    let schema = demo_schema();
    let rec = demo_record(&schema, 3, 500).unwrap();
    let e = RecordEncoder::new(&schema, Limits::default()).unwrap().encode(rec.clone()).unwrap();
    let d = tempfile::tempdir().unwrap();
    via_push(d.path(), &schema, opts(1 << 20), std::slice::from_ref(&rec));
    let r = ShardReader::open(d.path().join("e-00000.gshd")).unwrap();
    let stored = r.get(0).unwrap();
    assert_eq!(e.to_bytes(), stored.stored_bytes());
    assert_eq!(e.len(), stored.stored_bytes().len() as u64);
    assert_eq!(e.xxh3(), r.entry(0).unwrap().xxh3);
    assert_eq!(e.xxh3(), xxhash_rust::xxh3::xxh3_64(&e.to_bytes()));
    assert_eq!(e.key(), rec.key);
}

#[test]
fn encoder_errors_match_push_and_mismatched_encoders_are_refused() {
    let schema = demo_schema();
    let mut bad = demo_record(&schema, 1, 10).unwrap();
    bad.fields[2].raw.pop(); // K is f64[4]: 31 bytes
    let enc = RecordEncoder::new(&schema, Limits::default()).unwrap();
    let d = tempfile::tempdir().unwrap();
    let mut w = ShardSetWriter::create(d.path(), &schema, opts(1 << 20)).unwrap();
    let (e1, e2) = (enc.encode(bad.clone()).unwrap_err(), w.push(&bad).unwrap_err());
    assert_eq!(e1.to_string(), e2.to_string());
    assert!(e1.to_string().contains('K'), "{e1}");

    let rec = demo_record(&schema, 2, 10).unwrap();
    let mut other = schema.clone();
    other.name = "another".into();
    let foreign = RecordEncoder::new(&other, Limits::default()).unwrap();
    let err = w.push_encoded(&foreign.encode(rec.clone()).unwrap()).unwrap_err();
    assert!(err.to_string().contains("another schema"), "{err}");
    let tight = Limits { max_record_bytes: 1 << 20, ..Limits::default() };
    let limited = RecordEncoder::new(&schema, tight).unwrap();
    assert!(w.push_encoded(&limited.encode(rec.clone()).unwrap()).is_err());
    w.push_encoded(&enc.encode(rec).unwrap()).unwrap();
    assert_eq!(w.finish().unwrap().record_count, 1);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_records_encoded_or_pushed_are_byte_identical(seed in any::<u64>(), nrec in 0usize..12) {
        let mut rng = Rng(seed);
        let schema = random_schema(&mut rng);
        let recs: Vec<OwnedRecord> =
            (0..nrec).map(|i| random_record(&mut rng, &schema, i)).collect();
        let target = 64 + rng.next(400);
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        via_push(a.path(), &schema, opts(target), &recs);
        via_encoded(b.path(), &schema, opts(target), &recs);
        prop_assert_eq!(dir_bytes(a.path()), dir_bytes(b.path()));
    }
}
