//! The committed v1 golden shard must keep reading in every later version; every prefix of it
//! is rejected as truncated; a flipped byte in a record is a checksum mismatch of that record;
//! any single flipped byte anywhere is detected.
//!
//! Regenerate (only when deliberately changing the writer): `GELOC_WRITE_GOLDEN=1 cargo test
//! -p geloc-shard --test golden`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use geloc_shard::{
    DType, FieldSpec, OwnedRecord, ReadOptions, RecordBuilder, Schema, ShardError, ShardReader,
    ShardWriter,
};
use half::f16;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/v1.gshd")
}

fn golden_schema() -> Schema {
    Schema::new(
        "geloc-golden-v1",
        vec![
            FieldSpec::bytes("jpeg"),
            FieldSpec::array("depth", DType::F32, &[None, None]).zstd(3),
            FieldSpec::array("K", DType::F64, &[Some(4)]),
            FieldSpec::array("pts", DType::F16, &[None, None, Some(3)]).zstd(1),
            FieldSpec::array("valid", DType::U8, &[None, None]),
            FieldSpec::array("ids", DType::U64, &[Some(2)]),
            FieldSpec::utf8("label"),
        ],
    )
    .unwrap()
}

/// The golden content, spelled out independently of the library's demo generator.
fn golden_records(schema: &Schema) -> Vec<OwnedRecord> {
    let specs = [("golden/b/0002", 2u32, 3u32), ("golden/a/0001", 1, 4), ("golden/c/0000", 3, 1)];
    specs
        .iter()
        .enumerate()
        .map(|(i, &(key, h, w))| {
            let n = (h * w) as usize;
            let depth: Vec<f32> = (0..n).map(|j| 1.0 + 0.25 * j as f32 + i as f32).collect();
            let pts: Vec<f16> = (0..3 * n).map(|j| f16::from_f32(j as f32 * 0.5 - 1.0)).collect();
            let valid: Vec<u8> = (0..n).map(|j| (j % 2) as u8).collect();
            let jpeg: Vec<u8> =
                [0xff, 0xd8, 0xff, 0xe0].iter().copied().chain(0..(10 + i as u8)).collect();
            let mut b = RecordBuilder::new(schema, key);
            b.bytes("jpeg", &jpeg).unwrap();
            b.array("depth", &[h, w], &depth).unwrap();
            b.array("K", &[4], &[500.0, 502.5, 320.0 + i as f64, 240.0]).unwrap();
            b.array("pts", &[h, w, 3], &pts).unwrap();
            b.array("valid", &[h, w], &valid).unwrap();
            b.array("ids", &[2], &[i as u64, u64::MAX - i as u64]).unwrap();
            b.utf8("label", &format!("record {i}: ü")).unwrap();
            b.build().unwrap()
        })
        .collect()
}

fn write_golden_to(path: &std::path::Path) {
    let schema = golden_schema();
    let mut w = ShardWriter::create(path, &schema, Default::default()).unwrap();
    for r in golden_records(&schema) {
        w.push(&r).unwrap();
    }
    w.finish().unwrap();
}

fn golden_bytes() -> Vec<u8> {
    static WRITE: std::sync::Once = std::sync::Once::new();
    if std::env::var_os("GELOC_WRITE_GOLDEN").is_some() {
        WRITE.call_once(|| write_golden_to(&golden_path()));
    }
    std::fs::read(golden_path()).unwrap()
}

fn open(bytes: &[u8]) -> geloc_shard::Result<ShardReader> {
    ShardReader::from_bytes(bytes.to_vec(), "golden", ReadOptions::default())
}

#[test]
fn golden_reads_with_exact_content() {
    let _ = golden_bytes();
    let r = ShardReader::open(golden_path()).unwrap();
    assert_eq!((r.header().major, r.header().minor), (1, 0));
    assert_eq!(r.schema(), &golden_schema());
    let want = golden_records(&golden_schema());
    assert_eq!(r.len(), want.len() as u64);
    for (id, w) in want.iter().enumerate() {
        assert_eq!(&r.get_owned(id as u64).unwrap(), w);
        assert_eq!(r.find_key(&w.key), Some(id as u64));
    }
    let rec = r.get(1).unwrap();
    assert_eq!(rec.key(), "golden/a/0001");
    assert_eq!(rec.field("depth").unwrap().shape(), &[1, 4]);
    assert_eq!(rec.field("depth").unwrap().to_vec::<f32>().unwrap(), vec![2.0, 2.25, 2.5, 2.75]);
    assert_eq!(rec.field("K").unwrap().to_vec::<f64>().unwrap(), vec![500.0, 502.5, 321.0, 240.0]);
    assert_eq!(rec.field("label").unwrap().utf8().unwrap(), "record 1: ü");
    assert_eq!(r.first_key(), Some("golden/a/0001"));
    assert_eq!(r.last_key(), Some("golden/c/0000"));
    assert!(r.find_key("golden/a").is_none());
    assert!(r.verify_all().bad.is_empty());
}

#[test]
fn current_writer_reproduces_golden_bytes() {
    let golden = golden_bytes();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("again.gshd");
    write_golden_to(&p);
    assert_eq!(std::fs::read(&p).unwrap(), golden, "writer output changed; see FORMAT.md 11");
}

#[test]
fn every_prefix_is_truncated() {
    let g = golden_bytes();
    for n in 0..g.len() {
        match open(&g[..n]) {
            Err(ShardError::Truncated { .. }) => {}
            other => panic!("prefix of {n} bytes: expected Truncated, got {other:?}"),
        }
    }
    assert!(open(&g).is_ok());
}

#[test]
fn flipped_record_byte_is_that_records_checksum_mismatch() {
    let g = golden_bytes();
    let r = open(&g).unwrap();
    for id in 0..r.len() {
        let e = r.entry(id).unwrap();
        for off in e.offset..e.offset + e.length {
            for mask in [0x01u8, 0x80] {
                let mut m = g.clone();
                m[off as usize] ^= mask;
                let bad = open(&m).expect("metadata is untouched");
                match bad.get(id) {
                    Err(ShardError::ChecksumMismatch { record, .. }) => assert_eq!(record, id),
                    other => panic!("byte {off} of record {id}: got {other:?}"),
                }
                let report = bad.verify_all();
                assert_eq!(report.bad.len(), 1);
                assert_eq!(report.bad[0].0, id);
                for other in (0..r.len()).filter(|&o| o != id) {
                    assert!(bad.get(other).is_ok());
                }
            }
        }
    }
}

#[test]
fn every_single_byte_change_is_detected() {
    let g = golden_bytes();
    for off in 0..g.len() {
        let mut m = g.clone();
        m[off] ^= 0x20;
        let detected = match open(&m) {
            Err(_) => true,
            Ok(r) => !r.verify_all().bad.is_empty(),
        };
        assert!(detected, "flip at byte {off} went unnoticed");
    }
}

#[test]
fn version_and_magic_are_checked_first() {
    let g = golden_bytes();
    let mut m = g.clone();
    m[8] = 2;
    assert!(matches!(open(&m), Err(ShardError::UnsupportedVersion { major: 2, .. })));
    let mut m = g.clone();
    m[0] = b'X';
    assert!(matches!(open(&m), Err(ShardError::NotAShard { .. })));
    assert!(matches!(open(b"hello world, not a shard at all"), Err(ShardError::NotAShard { .. })));
}

/// Recompute the header checksum and the metadata digest after editing the header.
fn reseal_header(b: &mut [u8]) {
    use xxhash_rust::xxh3::{xxh3_64, Xxh3};
    let h = xxh3_64(&b[..56]);
    b[56..64].copy_from_slice(&h.to_le_bytes());
    let n = b.len();
    let data_offset = u64::from_le_bytes(b[40..48].try_into().unwrap()) as usize;
    let index_offset = u64::from_le_bytes(b[n - 56..n - 48].try_into().unwrap()) as usize;
    let mut d = Xxh3::new();
    d.update(&b[..data_offset]);
    d.update(&b[index_offset..n - 16]);
    let x = d.digest();
    b[n - 16..n - 8].copy_from_slice(&x.to_le_bytes());
}

#[test]
fn version_policy_minor_accepted_unknown_flag_refused() {
    let g = golden_bytes();
    let mut newer = g.clone();
    newer[10] = 7; // minor 1.7
    newer[48] = 0xaa; // a 1.7 meaning for `reserved`
    reseal_header(&mut newer);
    let r = open(&newer).unwrap();
    assert_eq!((r.header().major, r.header().minor), (1, 7));
    assert_eq!(r.get_owned(1).unwrap(), golden_records(&golden_schema())[1]);
    let mut flagged = g.clone();
    flagged[16] = 1;
    reseal_header(&mut flagged);
    assert!(matches!(open(&flagged), Err(ShardError::UnsupportedFlags { flags: 1, .. })));
    let mut unresealed = g.clone();
    unresealed[10] = 7;
    assert!(matches!(open(&unresealed), Err(ShardError::MetadataChecksumMismatch { .. })));
}
