//! Pair tables: parquet files with one row per pair (apache `parquet` crate, no arrow).
//!
//! Schema (all columns REQUIRED; message `geloc_pairs_v1`):
//!
//! | column | parquet type | meaning |
//! |---|---|---|
//! | `dataset` | BYTE_ARRAY (UTF8) | canonical dataset key (`co3d`, `scannetpp`, ...) |
//! | `split` | BYTE_ARRAY (UTF8) | split (`train`, `val`, `test`, ...) |
//! | `scene` | BYTE_ARRAY (UTF8) | scene name |
//! | `view_a`, `view_b` | BYTE_ARRAY (UTF8) | view ids; mined pairs have `view_a < view_b` |
//! | `overlap_ab`, `overlap_ba` | DOUBLE | covisibility a->b and b->a (NaN: not computed) |
//! | `corr_ab`, `corr_ba` | INT32 | depth-tested stride-8 correspondences a->b, b->a |
//! | `buckets` | INT32 | buckets both views serve: bit i = `Bucket::LANDSCAPE[i]` (bit 0 = 512x384 ... bit 4 = 512x160) |
//! | `source` | BYTE_ARRAY (UTF8) | `mined` or `imported` |
//! | `rotation_deg` | DOUBLE | relative rotation angle, degrees (NaN: unknown) |
//! | `baseline` | DOUBLE | distance between camera centres, scene units (NaN: unknown) |
//! | `score` | DOUBLE | the upstream pair file's score column (NaN: none) |
//!
//! Rows are written sorted by (dataset, split, scene, view_a, view_b, source) with zstd
//! compression, in row groups of at most [`ROW_GROUP`] rows; the same rows give the same bytes.
//! Files are written to `<path>.tmp` and renamed.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{Compression, ZstdLevel};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int32Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::RowAccessor;
use parquet::schema::parser::parse_message_type;

use crate::plan::{Catalog, SourcePairs};
use crate::PairsError;

/// Rows per parquet row group (also the most rows a [`TableWriter`] holds in memory).
pub const ROW_GROUP: usize = 1 << 13;

/// The parquet schema of a pair table.
pub const SCHEMA: &str = "message geloc_pairs_v1 {
  REQUIRED BYTE_ARRAY dataset (UTF8);
  REQUIRED BYTE_ARRAY split (UTF8);
  REQUIRED BYTE_ARRAY scene (UTF8);
  REQUIRED BYTE_ARRAY view_a (UTF8);
  REQUIRED BYTE_ARRAY view_b (UTF8);
  REQUIRED DOUBLE overlap_ab;
  REQUIRED DOUBLE overlap_ba;
  REQUIRED INT32 corr_ab;
  REQUIRED INT32 corr_ba;
  REQUIRED INT32 buckets;
  REQUIRED BYTE_ARRAY source (UTF8);
  REQUIRED DOUBLE rotation_deg;
  REQUIRED DOUBLE baseline;
  REQUIRED DOUBLE score;
}";

/// One row of a pair table.
#[derive(Debug, Clone, PartialEq)]
pub struct PairRow {
    /// Dataset key.
    pub dataset: String,
    /// Split.
    pub split: String,
    /// Scene.
    pub scene: String,
    /// First view id.
    pub view_a: String,
    /// Second view id.
    pub view_b: String,
    /// Overlap a -> b.
    pub overlap_ab: f64,
    /// Overlap b -> a.
    pub overlap_ba: f64,
    /// Correspondences a -> b.
    pub corr_ab: u32,
    /// Correspondences b -> a.
    pub corr_ba: u32,
    /// Bucket mask.
    pub buckets: u8,
    /// `mined` or `imported`.
    pub source: String,
    /// Rotation angle, degrees.
    pub rotation_deg: f64,
    /// Baseline.
    pub baseline: f64,
    /// Upstream score.
    pub score: f64,
}

impl PairRow {
    fn key(&self) -> (&str, &str, &str, &str, &str, &str) {
        (&self.dataset, &self.split, &self.scene, &self.view_a, &self.view_b, &self.source)
    }
}

fn table_err(path: &Path, reason: impl std::fmt::Display) -> PairsError {
    PairsError::Table { path: path.to_path_buf(), reason: reason.to_string() }
}

/// Sort rows into table order.
pub fn sort_rows(rows: &mut [PairRow]) {
    rows.sort_by(|a, b| a.key().cmp(&b.key()));
}

/// Write `rows` (sorted here) to `path`.
pub fn write_table(path: &Path, rows: &mut [PairRow]) -> Result<(), PairsError> {
    sort_rows(rows);
    let mut w = TableWriter::create(path)?;
    for r in rows.iter() {
        w.push(r.clone())?;
    }
    w.finish()?;
    Ok(())
}

/// Writes a pair table from rows given in table order, holding at most [`ROW_GROUP`] rows:
/// a row group is written each time that many are pending. The bytes equal
/// [`write_table`]'s for the same rows (it uses this writer). Written to `<path>.tmp`,
/// renamed by [`TableWriter::finish`].
pub struct TableWriter {
    path: std::path::PathBuf,
    tmp: std::path::PathBuf,
    writer: SerializedFileWriter<File>,
    pending: Vec<PairRow>,
    last: Option<PairRow>,
    rows: u64,
}

impl std::fmt::Debug for TableWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableWriter")
            .field("path", &self.path)
            .field("rows", &self.rows)
            .field("pending", &self.pending.len())
            .finish()
    }
}

impl TableWriter {
    /// Start the table `path` (writing `<path>.tmp`).
    pub fn create(path: &Path) -> Result<Self, PairsError> {
        let schema = Arc::new(parse_message_type(SCHEMA).map_err(|e| table_err(path, e))?);
        let level = ZstdLevel::try_new(3).map_err(|e| table_err(path, e))?;
        let props = Arc::new(
            WriterProperties::builder()
                .set_compression(Compression::ZSTD(level))
                .set_created_by("geloc-pairs v1".to_string())
                .build(),
        );
        let tmp = path.with_extension("parquet.tmp");
        let file =
            File::create(&tmp).map_err(|source| PairsError::Io { path: tmp.clone(), source })?;
        let writer =
            SerializedFileWriter::new(file, schema, props).map_err(|e| table_err(path, e))?;
        Ok(Self { path: path.to_path_buf(), tmp, writer, pending: Vec::new(), last: None, rows: 0 })
    }

    /// Append one row; it must not sort before the row appended last.
    pub fn push(&mut self, row: PairRow) -> Result<(), PairsError> {
        if let Some(l) = self.pending.last().or(self.last.as_ref()) {
            if row.key() < l.key() {
                let reason = format!(
                    "row {} / {} of scene {:?} pushed out of table order",
                    row.view_a, row.view_b, row.scene
                );
                return Err(table_err(&self.path, reason));
            }
        }
        self.pending.push(row);
        self.rows += 1;
        if self.pending.len() >= ROW_GROUP {
            self.flush()?;
        }
        Ok(())
    }

    /// Rows appended so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Rows held in memory, not yet written (at most [`ROW_GROUP`]).
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Write the pending rows as one row group.
    fn flush(&mut self) -> Result<(), PairsError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let path = self.path.as_path();
        let chunk = std::mem::take(&mut self.pending);
        self.last = chunk.last().cloned();
        let mut rg = self.writer.next_row_group().map_err(|e| table_err(path, e))?;
        let mut col = 0usize;
        while let Some(mut c) = rg.next_column().map_err(|e| table_err(path, e))? {
            let strings = |f: fn(&PairRow) -> &str| -> Vec<ByteArray> {
                chunk.iter().map(|r| ByteArray::from(f(r).as_bytes().to_vec())).collect()
            };
            let doubles = |f: fn(&PairRow) -> f64| -> Vec<f64> { chunk.iter().map(f).collect() };
            let ints = |f: fn(&PairRow) -> i32| -> Vec<i32> { chunk.iter().map(f).collect() };
            let r = match col {
                0 => c.typed::<ByteArrayType>().write_batch(&strings(|r| &r.dataset), None, None),
                1 => c.typed::<ByteArrayType>().write_batch(&strings(|r| &r.split), None, None),
                2 => c.typed::<ByteArrayType>().write_batch(&strings(|r| &r.scene), None, None),
                3 => c.typed::<ByteArrayType>().write_batch(&strings(|r| &r.view_a), None, None),
                4 => c.typed::<ByteArrayType>().write_batch(&strings(|r| &r.view_b), None, None),
                5 => c.typed::<DoubleType>().write_batch(&doubles(|r| r.overlap_ab), None, None),
                6 => c.typed::<DoubleType>().write_batch(&doubles(|r| r.overlap_ba), None, None),
                7 => {
                    c.typed::<Int32Type>().write_batch(&ints(|r| clamp_i32(r.corr_ab)), None, None)
                }
                8 => {
                    c.typed::<Int32Type>().write_batch(&ints(|r| clamp_i32(r.corr_ba)), None, None)
                }
                9 => {
                    c.typed::<Int32Type>().write_batch(&ints(|r| i32::from(r.buckets)), None, None)
                }
                10 => c.typed::<ByteArrayType>().write_batch(&strings(|r| &r.source), None, None),
                11 => c.typed::<DoubleType>().write_batch(&doubles(|r| r.rotation_deg), None, None),
                12 => c.typed::<DoubleType>().write_batch(&doubles(|r| r.baseline), None, None),
                _ => c.typed::<DoubleType>().write_batch(&doubles(|r| r.score), None, None),
            };
            r.map_err(|e| table_err(path, e))?;
            c.close().map_err(|e| table_err(path, e))?;
            col += 1;
        }
        rg.close().map_err(|e| table_err(path, e))?;
        Ok(())
    }

    /// Give up: close and remove the temporary file (nothing is renamed into place).
    pub fn abort(self) {
        let tmp = self.tmp.clone();
        drop(self);
        // Best effort: a leftover `.tmp` is never read as a table.
        let _ = std::fs::remove_file(tmp);
    }

    /// Write the last row group, close the file and rename it into place. Returns the rows.
    pub fn finish(mut self) -> Result<u64, PairsError> {
        self.flush()?;
        let path = self.path.clone();
        self.writer.close().map_err(|e| table_err(&path, e))?;
        std::fs::rename(&self.tmp, &path)
            .map_err(|source| PairsError::Io { path: path.clone(), source })?;
        Ok(self.rows)
    }
}

fn clamp_i32(v: u32) -> i32 {
    i32::try_from(v).unwrap_or(i32::MAX)
}

/// Read a pair table written by [`write_table`] (the schema is checked column by column).
pub fn read_table(path: &Path) -> Result<Vec<PairRow>, PairsError> {
    let rows = TableRows::open(path)?;
    let mut out = Vec::with_capacity(usize::try_from(rows.num_rows()).unwrap_or(0).min(1 << 24));
    for r in rows {
        out.push(r?);
    }
    Ok(out)
}

/// The rows of a pair table, read one at a time in file order (the parquet reader decodes
/// page by page, so memory does not grow with the table).
pub struct TableRows {
    path: std::path::PathBuf,
    num_rows: u64,
    iter: parquet::record::reader::RowIter<'static>,
    next: usize,
}

impl std::fmt::Debug for TableRows {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableRows").field("path", &self.path).field("next", &self.next).finish()
    }
}

impl TableRows {
    /// Open `path` and check its schema.
    pub fn open(path: &Path) -> Result<Self, PairsError> {
        let file = File::open(path)
            .map_err(|source| PairsError::Io { path: path.to_path_buf(), source })?;
        let reader = SerializedFileReader::new(file).map_err(|e| table_err(path, e))?;
        let expected = parse_message_type(SCHEMA).map_err(|e| table_err(path, e))?;
        let got = reader.metadata().file_metadata().schema();
        if got.get_fields() != expected.get_fields() {
            return Err(table_err(
                path,
                "schema differs from geloc_pairs_v1 (see geloc_pairs::table::SCHEMA)",
            ));
        }
        let num_rows = u64::try_from(reader.metadata().file_metadata().num_rows()).unwrap_or(0);
        let iter = parquet::record::reader::RowIter::from_file_into(Box::new(reader));
        Ok(Self { path: path.to_path_buf(), num_rows, iter, next: 0 })
    }

    /// Rows the file declares.
    pub fn num_rows(&self) -> u64 {
        self.num_rows
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn decode(&self, row: &parquet::record::Row, i: usize) -> Result<PairRow, PairsError> {
        let path = self.path.as_path();
        let e = |e: parquet::errors::ParquetError| table_err(path, format!("row {i}: {e}"));
        let s = |j: usize| row.get_string(j).cloned().map_err(e);
        let u = |j: usize| -> Result<u32, PairsError> {
            let v = row.get_int(j).map_err(e)?;
            u32::try_from(v).map_err(|_| table_err(path, format!("row {i}: negative count {v}")))
        };
        let buckets = row.get_int(9).map_err(e)?;
        Ok(PairRow {
            dataset: s(0)?,
            split: s(1)?,
            scene: s(2)?,
            view_a: s(3)?,
            view_b: s(4)?,
            overlap_ab: row.get_double(5).map_err(e)?,
            overlap_ba: row.get_double(6).map_err(e)?,
            corr_ab: u(7)?,
            corr_ba: u(8)?,
            buckets: u8::try_from(buckets)
                .ok()
                .filter(|b| *b < 32)
                .ok_or_else(|| table_err(path, format!("row {i}: bucket mask {buckets} > 31")))?,
            source: s(10)?,
            rotation_deg: row.get_double(11).map_err(e)?,
            baseline: row.get_double(12).map_err(e)?,
            score: row.get_double(13).map_err(e)?,
        })
    }
}

impl Iterator for TableRows {
    type Item = Result<PairRow, PairsError>;

    fn next(&mut self) -> Option<Self::Item> {
        let i = self.next;
        let row = self.iter.next()?;
        self.next += 1;
        Some(
            row.map_err(|e| table_err(&self.path, format!("row {i}: {e}")))
                .and_then(|r| self.decode(&r, i)),
        )
    }
}

/// Group table rows into plan sources by (dataset, split), in table order; the fingerprint of
/// a source is xxh3 of its rows' keys and masks.
pub fn catalog_from_rows(rows: &[PairRow]) -> Catalog {
    let mut out = Catalog::new();
    let mut text: std::collections::BTreeMap<(String, String), Vec<u8>> = Default::default();
    for r in rows {
        let key = (r.dataset.clone(), r.split.clone());
        out.entry(key.clone())
            .or_insert_with(|| SourcePairs { masks: Vec::new(), fingerprint: 0 })
            .masks
            .push(r.buckets);
        let t = text.entry(key).or_default();
        for f in [&r.scene, &r.view_a, &r.view_b, &r.source] {
            t.extend_from_slice(f.as_bytes());
            t.push(0);
        }
        t.push(r.buckets);
    }
    for (k, t) in text {
        if let Some(s) = out.get_mut(&k) {
            s.fingerprint = xxhash_rust::xxh3::xxh3_64(&t);
        }
    }
    out
}

/// Table rows (`source = "mined"`, score NaN) for pairs mined in `scene`.
pub fn rows_from_mined(
    scene: &dyn crate::views::SceneViews,
    split: &str,
    pairs: &[crate::mine::MinedPair],
) -> Result<Vec<PairRow>, PairsError> {
    pairs
        .iter()
        .map(|p| {
            Ok(PairRow {
                dataset: scene.dataset().to_string(),
                split: split.to_string(),
                scene: scene.scene().to_string(),
                view_a: scene.meta(p.a)?.id.clone(),
                view_b: scene.meta(p.b)?.id.clone(),
                overlap_ab: p.overlap_ab,
                overlap_ba: p.overlap_ba,
                corr_ab: p.corr_ab,
                corr_ba: p.corr_ba,
                buckets: p.buckets,
                source: "mined".to_string(),
                rotation_deg: p.rotation_deg,
                baseline: p.baseline,
                score: f64::NAN,
            })
        })
        .collect()
}

/// Merge the pair tables of partition runs (`geloc merge pairs`): the rows of every input,
/// in table order, written to `out`. The same rows give the same bytes, so the merged table
/// is byte-identical to a single run's. A pair (same table key) in two inputs is an error:
/// partitions split by scene, so that means overlapping inputs. The inputs (each in table
/// order, as [`write_table`] leaves them) are merged as streams: memory holds one row per
/// input and the writer's pending row group. Returns the row count.
pub fn merge_tables(inputs: &[&Path], out: &Path) -> Result<u64, PairsError> {
    let mut w = TableWriter::create(out)?;
    match merge_into(inputs, out, &mut w) {
        Ok(()) => w.finish(),
        Err(e) => {
            w.abort();
            Err(e)
        }
    }
}

fn merge_into(inputs: &[&Path], out: &Path, w: &mut TableWriter) -> Result<(), PairsError> {
    let mut streams = Vec::with_capacity(inputs.len());
    let mut heads: Vec<Option<PairRow>> = Vec::with_capacity(inputs.len());
    for p in inputs {
        let mut rows = TableRows::open(p)?;
        heads.push(rows.next().transpose()?);
        streams.push(rows);
    }
    let mut last: Option<(PairRow, usize)> = None;
    loop {
        let mut pick: Option<usize> = None;
        for (i, h) in heads.iter().enumerate() {
            if let Some(r) = h {
                if pick.and_then(|j| heads[j].as_ref()).is_none_or(|b| r.key() < b.key()) {
                    pick = Some(i);
                }
            }
        }
        let Some(i) = pick else { return Ok(()) };
        let Some(row) = heads[i].take() else { return Ok(()) };
        heads[i] = streams[i].next().transpose()?;
        if let Some(next) = &heads[i] {
            if next.key() < row.key() {
                let reason = format!("not in table order at scene {:?}", next.scene);
                return Err(table_err(inputs[i], reason));
            }
        }
        if let Some((prev, pi)) = &last {
            if prev.key() == row.key() {
                let reason = format!(
                    "pair {} / {} of scene {:?} is in {} and {}",
                    row.view_a,
                    row.view_b,
                    row.scene,
                    inputs[*pi].display(),
                    inputs[i].display()
                );
                return Err(table_err(out, reason));
            }
        }
        w.push(row.clone())?;
        last = Some((row, i));
    }
}

#[cfg(test)]
mod merge_tests {
    use super::*;
    use std::path::PathBuf;

    fn row(scene: &str, a: &str, b: &str, x: f64) -> PairRow {
        PairRow {
            dataset: "megadepth".into(),
            split: "train".into(),
            scene: scene.into(),
            view_a: a.into(),
            view_b: b.into(),
            overlap_ab: x,
            overlap_ba: 0.5,
            corr_ab: 10,
            corr_ba: 12,
            buckets: 0b11,
            source: "mined".into(),
            rotation_deg: 3.0,
            baseline: f64::NAN,
            score: f64::NAN,
        }
    }

    /// The streaming writer holds at most one row group, cuts row groups where
    /// `write_table` does (same bytes) and refuses rows out of table order.
    #[test]
    fn streaming_writer_holds_one_row_group() {
        let t = tempfile::tempdir().unwrap();
        let n = ROW_GROUP + 10;
        let all: Vec<PairRow> = (0..n)
            .map(|i| row(&format!("s{:02}", i / 4096), &format!("v{i:07}"), "w", 0.1))
            .collect();
        let streamed = t.path().join("streamed.parquet");
        let mut w = TableWriter::create(&streamed).unwrap();
        for r in &all {
            w.push(r.clone()).unwrap();
            assert!(w.pending() < ROW_GROUP, "a full row group is written at once");
        }
        assert_eq!(w.finish().unwrap(), n as u64);
        let whole = t.path().join("whole.parquet");
        write_table(&whole, &mut all.clone()).unwrap();
        assert_eq!(std::fs::read(&streamed).unwrap(), std::fs::read(&whole).unwrap());
        let f = SerializedFileReader::new(File::open(&streamed).unwrap()).unwrap();
        assert_eq!(f.metadata().num_row_groups(), 2);
        assert_eq!(TableRows::open(&streamed).unwrap().count(), n);

        let p = t.path().join("bad.parquet");
        let mut w = TableWriter::create(&p).unwrap();
        w.push(row("s2", "a", "b", 0.0)).unwrap();
        let e = w.push(row("s1", "a", "b", 0.0)).unwrap_err();
        assert!(e.to_string().contains("out of table order"), "{e}");
        w.abort();
        assert!(!p.exists() && !p.with_extension("parquet.tmp").exists());
    }

    #[test]
    fn merged_partitions_equal_the_whole_table() {
        let t = tempfile::tempdir().unwrap();
        let all: Vec<PairRow> = (0..9)
            .map(|i| {
                row(&format!("s{}", i % 4), &format!("v{i}"), &format!("w{i}"), i as f64 / 9.0)
            })
            .collect();
        let whole = t.path().join("whole.parquet");
        write_table(&whole, &mut all.clone()).unwrap();
        let mut parts = Vec::new();
        for k in 0..3 {
            let mut mine: Vec<PairRow> =
                all.iter().filter(|r| r.scene.as_bytes()[1] as usize % 3 == k).cloned().collect();
            let p = t.path().join(format!("p{k}.parquet"));
            write_table(&p, &mut mine).unwrap();
            parts.push(p);
        }
        let out = t.path().join("merged.parquet");
        let refs: Vec<&Path> = parts.iter().rev().map(PathBuf::as_path).collect();
        assert_eq!(merge_tables(&refs, &out).unwrap(), 9);
        assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&whole).unwrap());
        let dup = [parts[0].as_path(), parts[0].as_path()];
        let e = merge_tables(&dup, &t.path().join("dup.parquet")).unwrap_err();
        assert!(e.to_string().contains("p0.parquet and"), "{e}");
    }
}
