//! The checker's results as parquet (apache `parquet` crate, no arrow; the same library and
//! features as the pair tables). Schema `geloc_check_v2`, one row per checked pair, in the
//! order given (the CLI sorts by view keys); columns in [`SCHEMA`] and `docs/QA.md`.
//! Written to `<path>.tmp` and renamed; zstd level 3; the same rows give the same bytes.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{Compression, ZstdLevel};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int32Type, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::RowAccessor;
use parquet::schema::parser::parse_message_type;

use crate::check::PairCheck;
use crate::recover::Recovery;
use crate::QaError;

/// The parquet schema of a check table.
pub const SCHEMA: &str = "message geloc_check_v2 {
  REQUIRED BYTE_ARRAY dataset (UTF8);
  REQUIRED BYTE_ARRAY scene (UTF8);
  REQUIRED BYTE_ARRAY view_a (UTF8);
  REQUIRED BYTE_ARRAY view_b (UTF8);
  REQUIRED INT32 bucket;
  REQUIRED INT32 flags;
  REQUIRED BYTE_ARRAY flag_names (UTF8);
  REQUIRED DOUBLE overlap_ab;
  REQUIRED DOUBLE overlap_ba;
  REQUIRED DOUBLE in_grid_ab;
  REQUIRED DOUBLE in_grid_ba;
  REQUIRED INT32 valid_corr;
  REQUIRED BOOLEAN gcr_applies;
  REQUIRED INT32 tested;
  REQUIRED DOUBLE depth_consistency;
  REQUIRED DOUBLE median_rel_depth_err;
  REQUIRED DOUBLE median_rel_depth_err_all;
  REQUIRED DOUBLE median_depth_a;
  REQUIRED DOUBLE median_depth_b;
  REQUIRED DOUBLE gt_rotation_deg;
  REQUIRED DOUBLE baseline;
  REQUIRED INT32 pnp_n;
  REQUIRED INT64 pnp_seed;
  REQUIRED BOOLEAN paper_solved;
  REQUIRED DOUBLE paper_rot_err_deg;
  REQUIRED DOUBLE paper_trans_err_deg;
  REQUIRED INT32 paper_inliers;
  REQUIRED BOOLEAN robust_solved;
  REQUIRED DOUBLE robust_rot_err_deg;
  REQUIRED DOUBLE robust_trans_err_deg;
  REQUIRED INT32 robust_inliers;
  REQUIRED DOUBLE corr_overlap_ab;
  REQUIRED DOUBLE corr_overlap_ba;
  REQUIRED DOUBLE table_overlap_ab;
  REQUIRED DOUBLE table_overlap_ba;
}";

fn perr(path: &Path, e: impl std::fmt::Display) -> QaError {
    QaError::Parquet { path: path.to_path_buf(), detail: e.to_string() }
}

fn i32c(v: u32) -> i32 {
    i32::try_from(v).unwrap_or(i32::MAX)
}

/// Write `rows` to `path` (one row group per 65536 rows).
pub fn write_checks(path: &Path, rows: &[PairCheck]) -> Result<(), QaError> {
    let schema = Arc::new(parse_message_type(SCHEMA).map_err(|e| perr(path, e))?);
    let level = ZstdLevel::try_new(3).map_err(|e| perr(path, e))?;
    let props = Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::ZSTD(level))
            .set_created_by("geloc-qa v1".to_string())
            .build(),
    );
    let tmp = path.with_extension("parquet.tmp");
    let file = File::create(&tmp).map_err(|source| QaError::Io { path: tmp.clone(), source })?;
    let mut w = SerializedFileWriter::new(file, schema, props).map_err(|e| perr(path, e))?;
    for chunk in rows.chunks(1 << 16) {
        let mut rg = w.next_row_group().map_err(|e| perr(path, e))?;
        let mut col = 0usize;
        while let Some(mut c) = rg.next_column().map_err(|e| perr(path, e))? {
            let s = |f: &dyn Fn(&PairCheck) -> String| -> Vec<ByteArray> {
                chunk.iter().map(|r| ByteArray::from(f(r).into_bytes())).collect()
            };
            let d = |f: &dyn Fn(&PairCheck) -> f64| -> Vec<f64> { chunk.iter().map(f).collect() };
            let i = |f: &dyn Fn(&PairCheck) -> u32| -> Vec<i32> {
                chunk.iter().map(|r| i32c(f(r))).collect()
            };
            let b = |f: &dyn Fn(&PairCheck) -> bool| -> Vec<bool> { chunk.iter().map(f).collect() };
            let rec = |r: &PairCheck| -> Recovery { r.recovery };
            let res = match col {
                0 => c.typed::<ByteArrayType>().write_batch(&s(&|r| r.dataset.clone()), None, None),
                1 => c.typed::<ByteArrayType>().write_batch(&s(&|r| r.scene.clone()), None, None),
                2 => c.typed::<ByteArrayType>().write_batch(&s(&|r| r.view_a.clone()), None, None),
                3 => c.typed::<ByteArrayType>().write_batch(&s(&|r| r.view_b.clone()), None, None),
                4 => c.typed::<Int32Type>().write_batch(&i(&|r| r.bucket), None, None),
                5 => c.typed::<Int32Type>().write_batch(&i(&|r| r.flags), None, None),
                6 => c.typed::<ByteArrayType>().write_batch(&s(&|r| r.flag_names()), None, None),
                7 => c.typed::<DoubleType>().write_batch(&d(&|r| r.overlap_ab), None, None),
                8 => c.typed::<DoubleType>().write_batch(&d(&|r| r.overlap_ba), None, None),
                9 => c.typed::<DoubleType>().write_batch(&d(&|r| r.in_grid_ab), None, None),
                10 => c.typed::<DoubleType>().write_batch(&d(&|r| r.in_grid_ba), None, None),
                11 => c.typed::<Int32Type>().write_batch(&i(&|r| r.valid_corr), None, None),
                12 => c.typed::<BoolType>().write_batch(&b(&|r| r.gcr_applies), None, None),
                13 => c.typed::<Int32Type>().write_batch(&i(&|r| r.tested), None, None),
                14 => c.typed::<DoubleType>().write_batch(&d(&|r| r.depth_consistency), None, None),
                15 => {
                    c.typed::<DoubleType>().write_batch(&d(&|r| r.median_rel_depth_err), None, None)
                }
                16 => c.typed::<DoubleType>().write_batch(
                    &d(&|r| r.median_rel_depth_err_all),
                    None,
                    None,
                ),
                17 => c.typed::<DoubleType>().write_batch(&d(&|r| r.median_depth_a), None, None),
                18 => c.typed::<DoubleType>().write_batch(&d(&|r| r.median_depth_b), None, None),
                19 => c.typed::<DoubleType>().write_batch(&d(&|r| r.gt_rotation_deg), None, None),
                20 => c.typed::<DoubleType>().write_batch(&d(&|r| r.baseline), None, None),
                21 => c.typed::<Int32Type>().write_batch(&i(&|r| rec(r).n), None, None),
                22 => {
                    let v: Vec<i64> = chunk
                        .iter()
                        .map(|r| i64::from_le_bytes(r.recovery.seed.to_le_bytes()))
                        .collect();
                    c.typed::<Int64Type>().write_batch(&v, None, None)
                }
                23 => c.typed::<BoolType>().write_batch(&b(&|r| rec(r).paper_solved), None, None),
                24 => c.typed::<DoubleType>().write_batch(
                    &d(&|r| rec(r).paper_rot_err_deg),
                    None,
                    None,
                ),
                25 => c.typed::<DoubleType>().write_batch(
                    &d(&|r| rec(r).paper_trans_err_deg),
                    None,
                    None,
                ),
                26 => c.typed::<Int32Type>().write_batch(&i(&|r| rec(r).paper_inliers), None, None),
                27 => c.typed::<BoolType>().write_batch(&b(&|r| rec(r).robust_solved), None, None),
                28 => c.typed::<DoubleType>().write_batch(
                    &d(&|r| rec(r).robust_rot_err_deg),
                    None,
                    None,
                ),
                29 => c.typed::<DoubleType>().write_batch(
                    &d(&|r| rec(r).robust_trans_err_deg),
                    None,
                    None,
                ),
                30 => {
                    c.typed::<Int32Type>().write_batch(&i(&|r| rec(r).robust_inliers), None, None)
                }
                31 => c.typed::<DoubleType>().write_batch(&d(&|r| r.corr_overlap_ab), None, None),
                32 => c.typed::<DoubleType>().write_batch(&d(&|r| r.corr_overlap_ba), None, None),
                33 => c.typed::<DoubleType>().write_batch(&d(&|r| r.table_overlap_ab), None, None),
                34 => c.typed::<DoubleType>().write_batch(&d(&|r| r.table_overlap_ba), None, None),
                _ => return Err(perr(path, format!("column {col} is not in the schema"))),
            };
            res.map_err(|e| perr(path, e))?;
            c.close().map_err(|e| perr(path, e))?;
            col += 1;
        }
        rg.close().map_err(|e| perr(path, e))?;
    }
    w.close().map_err(|e| perr(path, e))?;
    std::fs::rename(&tmp, path).map_err(|source| QaError::Io { path: path.to_path_buf(), source })
}

/// Read a table written by [`write_checks`] (schema checked).
pub fn read_checks(path: &Path) -> Result<Vec<PairCheck>, QaError> {
    let file = File::open(path).map_err(|source| QaError::Io { path: path.into(), source })?;
    let reader = SerializedFileReader::new(file).map_err(|e| perr(path, e))?;
    let expected = parse_message_type(SCHEMA).map_err(|e| perr(path, e))?;
    if reader.metadata().file_metadata().schema().get_fields() != expected.get_fields() {
        return Err(perr(path, "schema differs from geloc_check_v2 (geloc_qa::table::SCHEMA)"));
    }
    let n = reader.metadata().file_metadata().num_rows();
    let mut rows = Vec::with_capacity(usize::try_from(n).unwrap_or(0).min(1 << 20));
    for (k, row) in reader.get_row_iter(None).map_err(|e| perr(path, e))?.enumerate() {
        let row = row.map_err(|e| perr(path, format!("row {k}: {e}")))?;
        let e = |e: parquet::errors::ParquetError| perr(path, format!("row {k}: {e}"));
        let s = |j: usize| row.get_string(j).cloned().map_err(e);
        let d = |j: usize| row.get_double(j).map_err(e);
        let u = |j: usize| -> Result<u32, QaError> {
            let v = row.get_int(j).map_err(e)?;
            u32::try_from(v).map_err(|_| perr(path, format!("row {k} column {j}: negative {v}")))
        };
        let b = |j: usize| row.get_bool(j).map_err(e);
        rows.push(PairCheck {
            dataset: s(0)?,
            scene: s(1)?,
            view_a: s(2)?,
            view_b: s(3)?,
            bucket: u(4)?,
            flags: u(5)?,
            overlap_ab: d(7)?,
            overlap_ba: d(8)?,
            in_grid_ab: d(9)?,
            in_grid_ba: d(10)?,
            valid_corr: u(11)?,
            gcr_applies: b(12)?,
            corr_overlap_ab: d(31)?,
            corr_overlap_ba: d(32)?,
            table_overlap_ab: d(33)?,
            table_overlap_ba: d(34)?,
            tested: u(13)?,
            depth_consistency: d(14)?,
            median_rel_depth_err: d(15)?,
            median_rel_depth_err_all: d(16)?,
            median_depth_a: d(17)?,
            median_depth_b: d(18)?,
            gt_rotation_deg: d(19)?,
            baseline: d(20)?,
            recovery: Recovery {
                n: u(21)?,
                seed: u64::from_le_bytes(row.get_long(22).map_err(e)?.to_le_bytes()),
                paper_solved: b(23)?,
                paper_rot_err_deg: d(24)?,
                paper_trans_err_deg: d(25)?,
                paper_inliers: u(26)?,
                robust_solved: b(27)?,
                robust_rot_err_deg: d(28)?,
                robust_trans_err_deg: d(29)?,
                robust_inliers: u(30)?,
            },
        });
    }
    Ok(rows)
}
