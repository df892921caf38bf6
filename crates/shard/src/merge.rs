//! Merging shard sets: [`concat_runs`] writes a new shard set whose records are given runs
//! of records of other sets, in the given order, copied byte for byte (no re-encoding).
//!
//! This is how partition outputs are combined (`geloc merge`): every partition wrote its
//! scenes' records in the single-machine order, so concatenating the scene runs of all
//! partitions in that order through a [`ShardSetWriter`] with the same options (prefix,
//! target shard size) rolls over at exactly the same records as a single-machine run and
//! gives the same shard files and manifest, byte for byte. Record checksums are verified
//! while copying.

use std::ops::Range;
use std::path::Path;

use crate::error::{Result, ShardError};
use crate::manifest::{Manifest, ShardSet};
use crate::schema::Schema;
use crate::set_writer::{SetOptions, ShardSetWriter};

/// A run of consecutive records of one input set: global ids `records` of `set`.
#[derive(Debug, Clone, Copy)]
pub struct Run<'a> {
    /// The input set.
    pub set: &'a ShardSet,
    /// Global record ids of the run.
    pub records: (u64, u64),
}

impl<'a> Run<'a> {
    /// Records `range` of `set`.
    pub fn new(set: &'a ShardSet, range: Range<u64>) -> Self {
        Run { set, records: (range.start, range.end) }
    }
}

/// Check that every run has schema `schema` and lies within its set (`out` names the
/// output in errors).
pub fn check_runs(out: &Path, schema: &Schema, runs: &[Run<'_>]) -> Result<u64> {
    let mut total = 0u64;
    for r in runs {
        if r.set.schema() != schema {
            let detail = "input shard sets have different schemas".to_string();
            return Err(ShardError::Manifest { path: out.to_path_buf(), detail });
        }
        let (a, b) = r.records;
        if a > b || b > r.set.len() {
            let detail = format!("run {a}..{b} outside a set of {} records", r.set.len());
            return Err(ShardError::Manifest { path: out.to_path_buf(), detail });
        }
        total += b - a;
    }
    Ok(total)
}

/// Push the records of `runs`, in order, into `w` (stored bytes copied, checksums
/// verified). Returns the number of records pushed. Call [`check_runs`] first.
pub fn push_runs(w: &mut ShardSetWriter, runs: &[Run<'_>]) -> Result<u64> {
    let mut n = 0u64;
    for r in runs {
        for id in r.records.0..r.records.1 {
            let rec = r.set.get(id)?;
            w.push_stored(&rec)?;
            n += 1;
        }
    }
    Ok(n)
}

/// Write the records of `runs`, in order, as the shard set `out` (options `opts`) and
/// return its manifest. Every input must have the schema `schema`; runs must lie within
/// their sets. Keys must stay unique per shard (the writer checks). A rerun keeps the
/// completed shards that match (the shard-set writer's resume rules).
pub fn concat_runs(
    out: &Path,
    schema: &Schema,
    opts: SetOptions,
    runs: &[Run<'_>],
) -> Result<Manifest> {
    check_runs(out, schema, runs)?;
    let mut w = ShardSetWriter::create(out, schema, opts)?;
    push_runs(&mut w, runs)?;
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DType, FieldSpec, ReadOptions, RecordBuilder, MANIFEST_NAME};

    fn schema() -> Schema {
        Schema::new(
            "merge-test",
            vec![FieldSpec::bytes("blob"), FieldSpec::array("depth", DType::F32, &[None]).zstd(3)],
        )
        .unwrap()
    }

    fn record(s: &Schema, i: usize) -> crate::OwnedRecord {
        let mut b = RecordBuilder::new(s, format!("d/scene{:02}/{i:03}", i / 3));
        let depth: Vec<f32> = (0..(i % 5 + 1) * 40).map(|k| (k * i) as f32 * 0.25).collect();
        b.bytes("blob", &vec![i as u8; 100 + 37 * i]).unwrap();
        b.array("depth", &[depth.len() as u32], &depth).unwrap();
        b.build().unwrap()
    }

    fn opts(prefix: &str) -> SetOptions {
        SetOptions {
            prefix: prefix.into(),
            target_shard_bytes: 2000,
            fsync: false,
            ..SetOptions::default()
        }
    }

    fn write(dir: &Path, s: &Schema, ids: &[usize]) -> ShardSet {
        let mut w = ShardSetWriter::create(dir, s, opts("p")).unwrap();
        for &i in ids {
            w.push(&record(s, i)).unwrap();
        }
        w.finish().unwrap();
        ShardSet::open(dir.join(MANIFEST_NAME), ReadOptions::default()).unwrap()
    }

    fn listing(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| {
                (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap())
            })
            .collect();
        v.sort();
        v
    }

    #[test]
    fn interleaved_runs_reproduce_the_single_set_bytes() {
        let t = tempfile::tempdir().unwrap();
        let s = schema();
        let all: Vec<usize> = (0..30).collect();
        write(&t.path().join("single"), &s, &all);
        // Scenes of 3 records alternate between two "partitions".
        let even: Vec<usize> = all.iter().copied().filter(|i| (i / 3) % 2 == 0).collect();
        let odd: Vec<usize> = all.iter().copied().filter(|i| (i / 3) % 2 == 1).collect();
        let a = write(&t.path().join("a"), &s, &even);
        let b = write(&t.path().join("b"), &s, &odd);
        let runs: Vec<Run<'_>> = (0..10u64)
            .map(|scene| {
                let set = if scene % 2 == 0 { &a } else { &b };
                let first = (scene / 2) * 3;
                Run::new(set, first..first + 3)
            })
            .collect();
        let out = t.path().join("merged");
        let m = concat_runs(&out, &s, opts("p"), &runs).unwrap();
        assert_eq!(m.record_count, 30);
        assert!(m.shards.len() > 3, "the test must exercise rollover");
        assert_eq!(listing(&out), listing(&t.path().join("single")));
        // A rerun keeps the (identical) shards and gives the same bytes again.
        concat_runs(&out, &s, opts("p"), &runs).unwrap();
        assert_eq!(listing(&out), listing(&t.path().join("single")));
    }

    #[test]
    fn refuses_bad_runs_and_schemas() {
        let t = tempfile::tempdir().unwrap();
        let s = schema();
        let a = write(&t.path().join("a"), &s, &[0, 1, 2]);
        let e = concat_runs(&t.path().join("o"), &s, opts("p"), &[Run::new(&a, 2..5)]);
        assert!(e.unwrap_err().to_string().contains("outside"));
        let other = Schema::new("other", vec![FieldSpec::bytes("blob")]).unwrap();
        let e = concat_runs(&t.path().join("o2"), &other, opts("p"), &[Run::new(&a, 0..1)]);
        assert!(e.unwrap_err().to_string().contains("schemas"));
    }

    #[test]
    fn corrupt_input_record_is_an_error() {
        let t = tempfile::tempdir().unwrap();
        let s = schema();
        let dir = t.path().join("a");
        write(&dir, &s, &[0, 1]);
        let shard = dir.join(crate::shard_file_name("p", 0));
        let mut bytes = std::fs::read(&shard).unwrap();
        let r = crate::ShardReader::open(&shard).unwrap();
        let off = r.entry(1).unwrap().offset as usize + 40;
        drop(r);
        bytes[off] ^= 0xff;
        std::fs::write(&shard, &bytes).unwrap();
        let a = ShardSet::open(dir.join(MANIFEST_NAME), ReadOptions::default()).unwrap();
        let e = concat_runs(&t.path().join("o"), &s, opts("p"), &[Run::new(&a, 0..2)]);
        assert!(matches!(e, Err(ShardError::ChecksumMismatch { record: 1, .. })), "{e:?}");
    }
}
