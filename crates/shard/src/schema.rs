//! The schema of a shard (docs/FORMAT.md section 4): named, typed fields with shape rules and
//! per-field compression, plus the [`Limits`] that bound every length a reader accepts.

use serde::{Deserialize, Serialize};

use crate::error::{Result, ShardError};

/// Element type of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    /// Unsigned 8-bit integers.
    U8,
    /// Signed 8-bit integers.
    I8,
    /// Unsigned 16-bit integers.
    U16,
    /// Signed 16-bit integers.
    I16,
    /// Unsigned 32-bit integers.
    U32,
    /// Signed 32-bit integers.
    I32,
    /// Unsigned 64-bit integers.
    U64,
    /// Signed 64-bit integers.
    I64,
    /// IEEE 754 binary16.
    F16,
    /// IEEE 754 binary32.
    F32,
    /// IEEE 754 binary64.
    F64,
    /// An opaque byte string (e.g. JPEG bytes).
    Bytes,
    /// A UTF-8 string.
    Utf8,
}

impl DType {
    /// Bytes per element for numeric types, `None` for `bytes` and `utf8`.
    pub fn item_size(self) -> Option<u64> {
        match self {
            DType::U8 | DType::I8 => Some(1),
            DType::U16 | DType::I16 | DType::F16 => Some(2),
            DType::U32 | DType::I32 | DType::F32 => Some(4),
            DType::U64 | DType::I64 | DType::F64 => Some(8),
            DType::Bytes | DType::Utf8 => None,
        }
    }

    /// The name used in the schema JSON.
    pub fn name(self) -> &'static str {
        match self {
            DType::U8 => "u8",
            DType::I8 => "i8",
            DType::U16 => "u16",
            DType::I16 => "i16",
            DType::U32 => "u32",
            DType::I32 => "i32",
            DType::U64 => "u64",
            DType::I64 => "i64",
            DType::F16 => "f16",
            DType::F32 => "f32",
            DType::F64 => "f64",
            DType::Bytes => "bytes",
            DType::Utf8 => "utf8",
        }
    }
}

/// How a field's payload is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// Raw bytes (JPEG and other pre-compressed data).
    None,
    /// One zstd frame at this level (1..=22).
    Zstd(i32),
}

/// One field of the schema.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FieldSpec {
    /// Field name, 1-64 bytes of `[A-Za-z0-9_.-]`.
    pub name: String,
    /// Element type.
    pub dtype: DType,
    /// Dimensions: `Some(n)` fixed, `None` stated per record. Empty for scalars, bytes, utf8.
    pub shape: Vec<Option<u32>>,
    /// Payload compression.
    pub compression: Compression,
}

impl FieldSpec {
    /// A numeric array field, uncompressed.
    pub fn array(name: &str, dtype: DType, shape: &[Option<u32>]) -> Self {
        FieldSpec {
            name: name.to_owned(),
            dtype,
            shape: shape.to_vec(),
            compression: Compression::None,
        }
    }
    /// A byte-string field (stored raw).
    pub fn bytes(name: &str) -> Self {
        FieldSpec::array(name, DType::Bytes, &[])
    }
    /// A UTF-8 string field.
    pub fn utf8(name: &str) -> Self {
        FieldSpec::array(name, DType::Utf8, &[])
    }
    /// The same field compressed with zstd at `level`.
    pub fn zstd(mut self, level: i32) -> Self {
        self.compression = Compression::Zstd(level);
        self
    }
    /// Number of dimensions.
    pub fn rank(&self) -> usize {
        self.shape.len()
    }
}

/// The schema: a name for the kind of data and the ordered fields of every record.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Schema {
    /// Free text naming the kind of data, e.g. `geloc-views`.
    pub name: String,
    /// Fields in record order.
    pub fields: Vec<FieldSpec>,
}

/// Maximum number of fields.
pub const MAX_FIELDS: usize = 64;
/// Maximum rank of a field.
pub const MAX_RANK: usize = 8;
/// Maximum key length in bytes.
pub const MAX_KEY_BYTES: usize = 4096;

impl Schema {
    /// Build and validate a schema.
    pub fn new(name: &str, fields: Vec<FieldSpec>) -> Result<Self> {
        let s = Schema { name: name.to_owned(), fields };
        s.validate()?;
        Ok(s)
    }

    /// Check the rules of FORMAT.md section 4.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(ShardError::Schema(m));
        if self.fields.is_empty() || self.fields.len() > MAX_FIELDS {
            return bad(format!("{} fields (must be 1..={MAX_FIELDS})", self.fields.len()));
        }
        for (i, f) in self.fields.iter().enumerate() {
            let ok_name = !f.name.is_empty()
                && f.name.len() <= 64
                && f.name.bytes().all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b));
            if !ok_name {
                return bad(format!("field {i}: invalid name {:?}", f.name));
            }
            if self.fields[..i].iter().any(|g| g.name == f.name) {
                return bad(format!("duplicate field name '{}'", f.name));
            }
            if f.shape.len() > MAX_RANK {
                return bad(format!("field '{}': rank {} > {MAX_RANK}", f.name, f.shape.len()));
            }
            if f.shape.contains(&Some(0)) {
                return bad(format!("field '{}': fixed dimensions must be positive", f.name));
            }
            if f.dtype.item_size().is_none() && !f.shape.is_empty() {
                return bad(format!(
                    "field '{}': {} fields must have shape []",
                    f.name,
                    f.dtype.name()
                ));
            }
            if let Compression::Zstd(l) = f.compression {
                if !(1..=22).contains(&l) {
                    return bad(format!("field '{}': zstd level {l} not in 1..=22", f.name));
                }
            }
        }
        Ok(())
    }

    /// Index of the field called `name`.
    pub fn field_index(&self, name: &str) -> Result<usize> {
        self.fields
            .iter()
            .position(|f| f.name == name)
            .ok_or_else(|| ShardError::NoSuchField(name.to_owned()))
    }

    /// The compact JSON stored in the shard header section.
    pub fn to_json(&self) -> Vec<u8> {
        // Serializing plain structs of strings, enums and integers cannot fail.
        serde_json::to_vec(self).unwrap_or_default()
    }

    /// Bytes of a record's directory including padding (FORMAT.md section 5).
    pub(crate) fn directory_len(&self) -> u64 {
        let raw: u64 = self.fields.iter().map(|f| 16 + 4 * f.rank() as u64).sum();
        crate::format::align8(raw)
    }
}

/// Bounds on every length a reader (or writer) accepts, checked before allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Maximum schema JSON bytes.
    pub max_schema_bytes: u64,
    /// Maximum records in one shard.
    pub max_records: u64,
    /// Maximum bytes of one record as stored.
    pub max_record_bytes: u64,
    /// Maximum decoded (raw) bytes of one field.
    pub max_field_bytes: u64,
    /// Maximum total key bytes in one shard.
    pub max_keys_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_schema_bytes: 1 << 20,
            max_records: 1 << 28,
            max_record_bytes: 1 << 30,
            max_field_bytes: 1 << 30,
            max_keys_bytes: 1 << 32,
        }
    }
}
