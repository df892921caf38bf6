//! Shard sets: rollover by size, manifest contents, determinism, resumption after a crash,
//! ShardSet lookups, the SkipAndCount policy, limits and manifest verification.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;

use geloc_shard::sample::{demo_key, demo_record, demo_schema};
use geloc_shard::{
    verify_manifest, Limits, ReadOptions, SetOptions, ShardError, ShardReader, ShardSet,
    ShardSetWriter, VerifyPolicy, MANIFEST_NAME,
};

fn opts() -> SetOptions {
    SetOptions {
        prefix: "t".into(),
        target_shard_bytes: 6000,
        fsync: false,
        ..SetOptions::default()
    }
}

fn write_set(dir: &Path, n: u64) -> geloc_shard::Manifest {
    let schema = demo_schema();
    let mut w = ShardSetWriter::create(dir, &schema, opts()).unwrap();
    for i in 0..n {
        w.push(&demo_record(&schema, i, 300).unwrap()).unwrap();
    }
    w.finish().unwrap()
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

#[test]
fn rollover_manifest_and_lookup() {
    let d = tempfile::tempdir().unwrap();
    let m = write_set(d.path(), 30);
    assert!(m.shards.len() >= 3, "30 records of ~1 KB at 6000 B per shard");
    assert_eq!(m.record_count, 30);
    for s in &m.shards {
        let r = ShardReader::open(d.path().join(&s.file)).unwrap();
        let data = r.footer().index_offset - r.header().data_offset;
        assert!(data <= 6000 || r.len() == 1, "{} holds {data} record bytes", s.file);
        assert_eq!(format!("{:016x}", r.file_xxh3()), s.xxh3);
        assert_eq!(r.len(), s.records);
    }
    let set = ShardSet::open(d.path().join(MANIFEST_NAME), ReadOptions::default()).unwrap();
    let schema = demo_schema();
    for i in 0..30 {
        assert_eq!(set.find_key(&demo_key(i)), Some(i));
        assert_eq!(set.get(i).unwrap().to_owned().unwrap(), demo_record(&schema, i, 300).unwrap());
    }
    assert!(set.get(30).is_err());
    assert!(verify_manifest(&d.path().join(MANIFEST_NAME), ReadOptions::default())
        .unwrap()
        .is_empty());
}

#[test]
fn identical_input_gives_identical_bytes() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    write_set(a.path(), 25);
    write_set(b.path(), 25);
    assert_eq!(dir_bytes(a.path()), dir_bytes(b.path()));
}

#[test]
fn rerun_after_crash_keeps_complete_shards_and_matches() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let m = write_set(a.path(), 25);
    let reference = dir_bytes(a.path());
    // Simulate a crash: completed first shards, a partial .tmp, no manifest.
    std::fs::copy(a.path().join(&m.shards[0].file), b.path().join(&m.shards[0].file)).unwrap();
    let partial = &reference[&m.shards[1].file];
    std::fs::write(
        b.path().join(format!("{}.tmp", m.shards[1].file)),
        &partial[..partial.len() / 2],
    )
    .unwrap();
    assert!(ShardSet::open(b.path().join(MANIFEST_NAME), ReadOptions::default()).is_err());
    let kept_before =
        std::fs::metadata(b.path().join(&m.shards[0].file)).unwrap().modified().unwrap();
    write_set(b.path(), 25);
    assert_eq!(dir_bytes(b.path()), reference);
    let kept_after =
        std::fs::metadata(b.path().join(&m.shards[0].file)).unwrap().modified().unwrap();
    assert_eq!(kept_before, kept_after, "the completed shard was kept, not rewritten");
}

#[test]
fn corrupt_kept_shard_is_rebuilt_and_changed_input_is_refused() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let m = write_set(a.path(), 25);
    let reference = dir_bytes(a.path());
    let mut bad = reference[&m.shards[0].file].clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 1;
    std::fs::write(b.path().join(&m.shards[0].file), &bad).unwrap();
    write_set(b.path(), 25);
    assert_eq!(dir_bytes(b.path()), reference);
    // Different input against kept shards: a clear error, not a silent mix.
    let schema = demo_schema();
    let mut w = ShardSetWriter::create(b.path(), &schema, opts()).unwrap();
    assert_eq!(w.committed_records(), 25);
    let err = w.push(&demo_record(&schema, 7, 300).unwrap()).unwrap_err();
    assert!(matches!(err, ShardError::ResumeMismatch { .. }), "{err}");
}

#[test]
fn skip_committed_resumes_without_repushing() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let m = write_set(a.path(), 25);
    for s in &m.shards[..2] {
        std::fs::copy(a.path().join(&s.file), b.path().join(&s.file)).unwrap();
    }
    let schema = demo_schema();
    let mut w = ShardSetWriter::create(b.path(), &schema, opts()).unwrap();
    let skip = w.skip_committed().unwrap();
    assert_eq!(skip, m.shards[0].records + m.shards[1].records);
    for i in skip..25 {
        w.push(&demo_record(&schema, i, 300).unwrap()).unwrap();
    }
    w.finish().unwrap();
    assert_eq!(dir_bytes(b.path()), dir_bytes(a.path()));
}

#[test]
fn verify_manifest_names_bad_shard_and_record() {
    let d = tempfile::tempdir().unwrap();
    let m = write_set(d.path(), 25);
    let p = d.path().join(&m.shards[1].file);
    let r = ShardReader::open(&p).unwrap();
    let e = r.entry(2).unwrap();
    drop(r);
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[(e.offset + e.length / 2) as usize] ^= 0x40;
    std::fs::write(&p, &bytes).unwrap();
    let problems = verify_manifest(&d.path().join(MANIFEST_NAME), ReadOptions::default()).unwrap();
    let records: Vec<Option<u64>> = problems.iter().map(|p| p.record).collect();
    assert!(records.contains(&Some(2)), "{problems:?}");
    assert!(problems.iter().all(|x| x.path == p));
    assert!(
        problems.iter().any(|x| matches!(x.error, ShardError::Manifest { .. })),
        "xxh3 differs"
    );
    // SkipAndCount leaves the bad record out of a batch and counts it.
    let opts = ReadOptions { policy: VerifyPolicy::SkipAndCount, ..ReadOptions::default() };
    let r = ShardReader::open_with(&p, opts).unwrap();
    let batch = r.read_batch(&[3, 2, 0]).unwrap();
    assert_eq!(batch.skipped, vec![2]);
    assert!(batch.records[1].is_none() && batch.records[0].is_some() && batch.records[2].is_some());
    assert_eq!(r.skipped_count(), 1);
    let set = ShardSet::open(d.path().join(MANIFEST_NAME), opts).unwrap();
    let g = m.shards[1].first_record + 2;
    let batch = set.read_batch(&[g + 1, 0, g, 24]).unwrap();
    assert_eq!(batch.skipped, vec![g]);
    let keys: Vec<Option<String>> =
        batch.records.iter().map(|r| r.as_ref().map(|r| r.key().to_owned())).collect();
    assert_eq!(keys, vec![Some(demo_key(g + 1)), Some(demo_key(0)), None, Some(demo_key(24))]);
    let strict_set = ShardSet::open(d.path().join(MANIFEST_NAME), ReadOptions::default()).unwrap();
    assert!(matches!(
        strict_set.read_batch(&[0, g]),
        Err(ShardError::ChecksumMismatch { record: 2, .. })
    ));
    let strict = ShardReader::open(&p).unwrap();
    assert!(matches!(strict.read_batch(&[2]), Err(ShardError::ChecksumMismatch { record: 2, .. })));
}

#[test]
fn limits_bound_reader_and_writer() {
    let d = tempfile::tempdir().unwrap();
    let m = write_set(d.path(), 4);
    let p = d.path().join(&m.shards[0].file);
    let tight = Limits { max_field_bytes: 64, ..Limits::default() };
    let r = ShardReader::open_with(&p, ReadOptions { limits: tight, ..ReadOptions::default() })
        .unwrap();
    assert!(matches!(r.get(0), Err(ShardError::BadField { ref field, .. }) if field == "rgb"));
    let few = Limits { max_records: 1, ..Limits::default() };
    let many = ShardReader::open_with(&p, ReadOptions { limits: few, ..ReadOptions::default() });
    assert!(matches!(many, Err(ShardError::LimitExceeded { what: "record count", .. })));
    let schema = demo_schema();
    let mut w =
        ShardSetWriter::create(d.path().join("w"), &schema, SetOptions { limits: tight, ..opts() })
            .unwrap();
    assert!(w.push(&demo_record(&schema, 0, 300).unwrap()).is_err());
}

#[test]
fn duplicate_keys_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let schema = demo_schema();
    let mut w =
        geloc_shard::ShardWriter::create(d.path().join("x.gshd"), &schema, Limits::default())
            .unwrap();
    let r = demo_record(&schema, 3, 10).unwrap();
    w.push(&r).unwrap();
    w.push(&r).unwrap();
    assert!(matches!(w.finish(), Err(ShardError::DuplicateKey { .. })));
    assert!(!d.path().join("x.gshd").exists());
    assert!(!d.path().join("x.gshd.tmp").exists(), "an unfinished writer removes its .tmp");
}

/// Finished shards (renamed into place) in `dir`.
fn finished_shards(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().ends_with(".gshd"))
        .count()
}

#[test]
fn will_finish_shard_predicts_every_rollover() {
    let d = tempfile::tempdir().unwrap();
    let schema = demo_schema();
    let enc = geloc_shard::RecordEncoder::new(&schema, Limits::default()).unwrap();
    let mut w = ShardSetWriter::create(d.path(), &schema, opts()).unwrap();
    let mut predicted = 0;
    for i in 0..40u64 {
        // Records of varying size, so that rollovers fall at irregular places.
        let rec =
            enc.encode(demo_record(&schema, i, 100 + (i as usize * 37) % 400).unwrap()).unwrap();
        let before = finished_shards(d.path());
        let will = w.will_finish_shard(rec.len());
        w.push_encoded(&rec).unwrap();
        let after = finished_shards(d.path());
        assert_eq!(after - before, usize::from(will), "record {i}");
        predicted += usize::from(will);
    }
    let m = w.finish().unwrap();
    assert!(predicted >= 3, "only {predicted} rollovers");
    assert_eq!(m.shards.len(), predicted + 1);

    // Re-running over the kept shards: they are complete already, so passing them finishes
    // nothing anew.
    let mut w = ShardSetWriter::create(d.path(), &schema, opts()).unwrap();
    for i in 0..40u64 {
        let rec =
            enc.encode(demo_record(&schema, i, 100 + (i as usize * 37) % 400).unwrap()).unwrap();
        assert!(!w.will_finish_shard(rec.len()), "record {i} of a kept shard");
        w.push_encoded(&rec).unwrap();
    }
    assert_eq!(w.finish().unwrap(), m);
}
