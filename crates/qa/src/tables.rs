//! Small column tables written as parquet next to the HTML report (one per plot), so that
//! programs read the same numbers people see. Columns are UTF8 strings, INT64 or DOUBLE, all
//! REQUIRED; the schema is built from the column names (message `geloc_report_<name>`).

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{Compression, ZstdLevel};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::parser::parse_message_type;

use crate::QaError;

/// One column.
#[derive(Debug, Clone, PartialEq)]
pub enum Col {
    /// UTF8 strings.
    Str(Vec<String>),
    /// 64-bit integers.
    I64(Vec<i64>),
    /// Doubles.
    F64(Vec<f64>),
}

impl Col {
    fn len(&self) -> usize {
        match self {
            Col::Str(v) => v.len(),
            Col::I64(v) => v.len(),
            Col::F64(v) => v.len(),
        }
    }
}

/// A named table of equal-length columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Table name (file stem; `[a-z0-9_]`).
    pub name: String,
    /// (column name, values).
    pub columns: Vec<(String, Col)>,
}

fn perr(path: &Path, e: impl std::fmt::Display) -> QaError {
    QaError::Parquet { path: path.to_path_buf(), detail: e.to_string() }
}

impl Table {
    /// The parquet message type of this table.
    pub fn schema(&self) -> String {
        let mut s = format!("message geloc_report_{} {{\n", self.name);
        for (n, c) in &self.columns {
            let t = match c {
                Col::Str(_) => "BYTE_ARRAY",
                Col::I64(_) => "INT64",
                Col::F64(_) => "DOUBLE",
            };
            let ann = if matches!(c, Col::Str(_)) { " (UTF8)" } else { "" };
            s.push_str(&format!("  REQUIRED {t} {n}{ann};\n"));
        }
        s.push('}');
        s
    }

    /// Write `<dir>/<name>.parquet`.
    pub fn write(&self, dir: &Path) -> Result<(), QaError> {
        let path = dir.join(format!("{}.parquet", self.name));
        let n = self.columns.first().map_or(0, |c| c.1.len());
        if let Some((name, _)) = self.columns.iter().find(|c| c.1.len() != n) {
            return Err(perr(&path, format!("column {name} has a different length")));
        }
        let schema = Arc::new(parse_message_type(&self.schema()).map_err(|e| perr(&path, e))?);
        let level = ZstdLevel::try_new(3).map_err(|e| perr(&path, e))?;
        let props = Arc::new(
            WriterProperties::builder()
                .set_compression(Compression::ZSTD(level))
                .set_created_by("geloc-qa report v1".to_string())
                .build(),
        );
        let tmp = path.with_extension("parquet.tmp");
        let file =
            File::create(&tmp).map_err(|source| QaError::Io { path: tmp.clone(), source })?;
        let mut w = SerializedFileWriter::new(file, schema, props).map_err(|e| perr(&path, e))?;
        let mut rg = w.next_row_group().map_err(|e| perr(&path, e))?;
        let mut k = 0usize;
        while let Some(mut c) = rg.next_column().map_err(|e| perr(&path, e))? {
            let res = match self.columns.get(k).map(|c| &c.1) {
                Some(Col::Str(v)) => {
                    let b: Vec<ByteArray> =
                        v.iter().map(|s| ByteArray::from(s.as_bytes().to_vec())).collect();
                    c.typed::<ByteArrayType>().write_batch(&b, None, None)
                }
                Some(Col::I64(v)) => c.typed::<Int64Type>().write_batch(v, None, None),
                Some(Col::F64(v)) => c.typed::<DoubleType>().write_batch(v, None, None),
                None => return Err(perr(&path, "more columns than the schema")),
            };
            res.map_err(|e| perr(&path, e))?;
            c.close().map_err(|e| perr(&path, e))?;
            k += 1;
        }
        rg.close().map_err(|e| perr(&path, e))?;
        w.close().map_err(|e| perr(&path, e))?;
        std::fs::rename(&tmp, &path).map_err(|source| QaError::Io { path: path.clone(), source })
    }

    /// Read a table written by [`Table::write`] (column types from the file).
    pub fn read(path: &Path) -> Result<Table, QaError> {
        let file = File::open(path).map_err(|source| QaError::Io { path: path.into(), source })?;
        let reader = SerializedFileReader::new(file).map_err(|e| perr(path, e))?;
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("").to_owned();
        let mut columns: Vec<(String, Col)> = Vec::new();
        for row in reader.get_row_iter(None).map_err(|e| perr(path, e))? {
            let row = row.map_err(|e| perr(path, e))?;
            for (j, (cname, field)) in row.get_column_iter().enumerate() {
                if columns.len() <= j {
                    let c = match field {
                        Field::Str(_) => Col::Str(Vec::new()),
                        Field::Long(_) => Col::I64(Vec::new()),
                        _ => Col::F64(Vec::new()),
                    };
                    columns.push((cname.clone(), c));
                }
                match (&mut columns[j].1, field) {
                    (Col::Str(v), Field::Str(s)) => v.push(s.clone()),
                    (Col::I64(v), Field::Long(x)) => v.push(*x),
                    (Col::F64(v), Field::Double(x)) => v.push(*x),
                    _ => return Err(perr(path, format!("column {cname}: unexpected type"))),
                }
            }
        }
        Ok(Table { name, columns })
    }

    /// The column called `name`.
    pub fn col(&self, name: &str) -> Option<&Col> {
        self.columns.iter().find(|c| c.0 == name).map(|c| &c.1)
    }
}
