//! NumPy `.npy` arrays: format versions 1.0, 2.0 and 3.0, C and Fortran order, scalar dtypes
//! (`b1 i1 u1 i2 u2 i4 u4 i8 u8 f2 f4 f8`, either byte order, `S<n>`, `U<n>`) and flat
//! structured dtypes (a list of `(name, scalar dtype)` fields, as in DUSt3R's pair files, e.g.
//! MegaDepth `pairs` with fields `scene_id, im1_id, im2_id, score`).
//!
//! Layout (numpy `lib/format.py`): `\x93NUMPY`, major, minor, header length (u16 LE for 1.x,
//! u32 LE for 2.x/3.x), a Python dict literal `{'descr': ..., 'fortran_order': ...,
//! 'shape': (...)}` (latin-1, UTF-8 for 3.x), then the raw data. Object arrays (`|O`, i.e.
//! pickles) are refused with [`ErrorKind::Unsupported`]. The data length is checked against
//! the header before anything is allocated.

use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::npy_header::{parse_literal, Literal};
use crate::limits::{read_file, Limits};

/// Element kind of a scalar dtype.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarKind {
    /// `?` / `b1`.
    Bool,
    /// Signed integer.
    Int,
    /// Unsigned integer.
    UInt,
    /// IEEE float (2, 4 or 8 bytes).
    Float,
    /// Fixed-size byte string `S<n>`.
    Bytes,
    /// Fixed-size UCS-4 string `U<n>` (itemsize 4n).
    Unicode,
}

/// A scalar dtype: kind, item size in bytes, byte order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scalar {
    /// Kind.
    pub kind: ScalarKind,
    /// Bytes per item.
    pub size: usize,
    /// Big-endian storage.
    pub big_endian: bool,
}

/// One field of a structured dtype.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Field name.
    pub name: String,
    /// Field type.
    pub dtype: Scalar,
    /// Byte offset within a record.
    pub offset: usize,
}

/// An array dtype.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dtype {
    /// A scalar dtype.
    Scalar(Scalar),
    /// A flat structured dtype.
    Structured(Vec<Field>),
}

impl Dtype {
    /// Bytes per element.
    pub fn itemsize(&self) -> usize {
        match self {
            Dtype::Scalar(s) => s.size,
            Dtype::Structured(f) => f.iter().map(|f| f.dtype.size).sum(),
        }
    }
}

/// A decoded `.npy` array; `data` holds the raw bytes in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Element type.
    pub dtype: Dtype,
    /// Shape (empty for a 0-d scalar).
    pub shape: Vec<usize>,
    /// Whether `data` is in Fortran (column-major) order.
    pub fortran_order: bool,
    /// Raw element bytes.
    pub data: Vec<u8>,
}

fn parse_scalar(s: &str) -> Result<Scalar, ErrorKind> {
    let bad = || ErrorKind::Unsupported(format!("dtype {s:?}"));
    if !s.is_ascii() {
        return Err(bad());
    }
    let (order, rest) = match s.as_bytes().first() {
        Some(b'<') | Some(b'=') => (false, &s[1..]),
        Some(b'>') => (true, &s[1..]),
        Some(b'|') => (false, &s[1..]),
        _ => (false, s),
    };
    let code = rest.chars().next().ok_or_else(bad)?;
    let n: usize = if rest.len() > 1 { rest[1..].parse().map_err(|_| bad())? } else { 1 };
    let (kind, size) = match code {
        '?' | 'b' if code == '?' || n == 1 => (ScalarKind::Bool, 1),
        'i' if matches!(n, 1 | 2 | 4 | 8) => (ScalarKind::Int, n),
        'u' if matches!(n, 1 | 2 | 4 | 8) => (ScalarKind::UInt, n),
        'f' if matches!(n, 2 | 4 | 8) => (ScalarKind::Float, n),
        'S' if n <= 1 << 20 => (ScalarKind::Bytes, n),
        'U' if n <= 1 << 18 => (ScalarKind::Unicode, n * 4),
        'O' => return Err(ErrorKind::Unsupported("object dtype (pickled data)".into())),
        _ => return Err(bad()),
    };
    Ok(Scalar { kind, size, big_endian: order && size > 1 })
}

fn parse_dtype(lit: &Literal) -> Result<Dtype, ErrorKind> {
    match lit {
        Literal::Str(s) => Ok(Dtype::Scalar(parse_scalar(s)?)),
        Literal::List(items) => {
            let mut fields = Vec::with_capacity(items.len().min(256));
            let mut offset = 0usize;
            for it in items {
                let Literal::Tuple(t) = it else {
                    return Err(ErrorKind::Invalid("structured dtype entry is not a tuple".into()));
                };
                match t.as_slice() {
                    [Literal::Str(name), Literal::Str(ty)] => {
                        let dtype = parse_scalar(ty)?;
                        fields.push(Field { name: name.clone(), dtype, offset });
                        offset += dtype.size;
                    }
                    _ => {
                        return Err(ErrorKind::Unsupported(
                            "structured field with sub-array shape or nested dtype".into(),
                        ))
                    }
                }
            }
            if fields.len() > 4096 {
                return Err(ErrorKind::TooLarge {
                    what: "structured fields",
                    got: fields.len() as u64,
                    limit: 4096,
                });
            }
            Ok(Dtype::Structured(fields))
        }
        _ => Err(ErrorKind::Invalid("descr is neither a string nor a list".into())),
    }
}

/// Parses `.npy` bytes.
pub fn parse_npy(buf: &[u8], limits: &Limits) -> Result<NpyArray, ErrorKind> {
    if buf.len() < 10 || &buf[..6] != b"\x93NUMPY" {
        let found = String::from_utf8_lossy(&buf[..buf.len().min(6)]).into_owned();
        return Err(ErrorKind::BadMagic { expected: "\\x93NUMPY", found });
    }
    let (major, minor) = (buf[6], buf[7]);
    let (hlen, start) = match major {
        1 => (usize::from(u16::from_le_bytes([buf[8], buf[9]])), 10),
        2 | 3 => {
            let b = buf.get(8..12).ok_or(ErrorKind::Truncated {
                what: "npy header length",
                offset: 8,
                needed: 4,
                available: (buf.len() - 8) as u64,
            })?;
            (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12)
        }
        _ => return Err(ErrorKind::Unsupported(format!("npy format version {major}.{minor}"))),
    };
    Limits::check("npy header length", hlen as u64, 1 << 20)?;
    let header = buf.get(start..start + hlen).ok_or(ErrorKind::Truncated {
        what: "npy header",
        offset: start as u64,
        needed: hlen as u64,
        available: buf.len().saturating_sub(start) as u64,
    })?;
    let header: String = if major == 3 {
        std::str::from_utf8(header)
            .map_err(|_| ErrorKind::Invalid("npy 3.0 header is not UTF-8".into()))?
            .to_owned()
    } else {
        header.iter().map(|&b| char::from(b)).collect() // latin-1
    };
    let Literal::Dict(entries) = parse_literal(&header)? else {
        return Err(ErrorKind::Invalid("npy header is not a dict".into()));
    };
    let get = |k: &str| entries.iter().find(|(key, _)| key == k).map(|(_, v)| v);
    let dtype = parse_dtype(
        get("descr").ok_or_else(|| ErrorKind::Invalid("npy header lacks 'descr'".into()))?,
    )?;
    let fortran_order = match get("fortran_order") {
        Some(Literal::Bool(b)) => *b,
        _ => return Err(ErrorKind::Invalid("npy header lacks boolean 'fortran_order'".into())),
    };
    let shape: Vec<u64> = match get("shape") {
        Some(Literal::Tuple(t)) => t
            .iter()
            .map(|d| match d {
                Literal::Int(v) if *v >= 0 => Ok(*v as u64),
                _ => Err(ErrorKind::Invalid("npy shape entry is not a non-negative int".into())),
            })
            .collect::<Result<_, _>>()?,
        _ => return Err(ErrorKind::Invalid("npy header lacks tuple 'shape'".into())),
    };
    if shape.len() > 32 {
        return Err(ErrorKind::TooLarge { what: "npy ndim", got: shape.len() as u64, limit: 32 });
    }
    let nbytes = limits.array_bytes(&shape, dtype.itemsize() as u64)?;
    let data_start = start + hlen;
    let avail = buf.len() - data_start;
    if (avail as u64) < nbytes {
        return Err(ErrorKind::Truncated {
            what: "npy data",
            offset: data_start as u64,
            needed: nbytes,
            available: avail as u64,
        });
    }
    let data = buf[data_start..data_start + nbytes as usize].to_vec();
    Ok(NpyArray {
        dtype,
        shape: shape.into_iter().map(|d| d as usize).collect(),
        fortran_order,
        data,
    })
}

/// Reads a `.npy` file.
pub fn read_npy(path: &Path, limits: &Limits) -> Result<NpyArray, FormatError> {
    let buf = read_file(path, Format::Npy, limits)?;
    parse_npy(&buf, limits).with_path(path, Format::Npy)
}

/// The item's bytes as a little-endian 8-byte buffer (zero-extended).
fn le8(s: Scalar, b: &[u8]) -> [u8; 8] {
    let mut a = [0u8; 8];
    let n = s.size.min(8).min(b.len());
    if s.big_endian {
        for (i, v) in b[..n].iter().rev().enumerate() {
            a[i] = *v;
        }
    } else {
        a[..n].copy_from_slice(&b[..n]);
    }
    a
}

fn scalar_f64(s: Scalar, b: &[u8]) -> Option<f64> {
    let a = le8(s, b);
    Some(match (s.kind, s.size) {
        (ScalarKind::Float, 2) => f64::from(half::f16::from_le_bytes([a[0], a[1]])),
        (ScalarKind::Float, 4) => f64::from(f32::from_le_bytes([a[0], a[1], a[2], a[3]])),
        (ScalarKind::Float, 8) => f64::from_le_bytes(a),
        (ScalarKind::UInt, _) => u64::from_le_bytes(a) as f64,
        (ScalarKind::Int | ScalarKind::Bool, _) => scalar_i64(s, b)? as f64,
        _ => return None,
    })
}

fn scalar_i64(s: Scalar, b: &[u8]) -> Option<i64> {
    let a = le8(s, b);
    match s.kind {
        ScalarKind::Bool => Some(i64::from(a[0] != 0)),
        ScalarKind::UInt => i64::try_from(u64::from_le_bytes(a)).ok(),
        ScalarKind::Int => {
            let shift = 64 - 8 * s.size as u32;
            Some((i64::from_le_bytes(a) << shift) >> shift)
        }
        _ => None,
    }
}

impl NpyArray {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Calls `f` with the storage element index of each element, in C (row-major) order,
    /// without materialising an index table.
    fn for_each_c_order(
        &self,
        mut f: impl FnMut(usize) -> Result<(), ErrorKind>,
    ) -> Result<(), ErrorKind> {
        let n = self.len();
        if !self.fortran_order || self.shape.len() < 2 {
            return (0..n).try_for_each(f);
        }
        // Fortran strides (in elements): 1, d0, d0*d1, ...
        let mut strides = Vec::with_capacity(self.shape.len());
        let mut acc = 1usize;
        for d in &self.shape {
            strides.push(acc);
            acc = acc.saturating_mul(*d);
        }
        let mut idx = vec![0usize; self.shape.len()];
        let mut off = 0usize;
        for _ in 0..n {
            f(off)?;
            // Increment the C-order multi-index (last axis fastest), updating the offset.
            for k in (0..idx.len()).rev() {
                idx[k] += 1;
                off += strides[k];
                if idx[k] < self.shape[k] {
                    break;
                }
                off -= strides[k] * idx[k];
                idx[k] = 0;
            }
        }
        Ok(())
    }

    fn scalar(&self) -> Result<Scalar, ErrorKind> {
        match &self.dtype {
            Dtype::Scalar(s) => Ok(*s),
            Dtype::Structured(_) => {
                Err(ErrorKind::Invalid("structured array: use field_* accessors".into()))
            }
        }
    }

    fn collect<T>(
        &self,
        s: Scalar,
        base: usize,
        stride: usize,
        f: impl Fn(Scalar, &[u8]) -> Option<T>,
    ) -> Result<Vec<T>, ErrorKind> {
        let mut out = Vec::with_capacity(self.len());
        self.for_each_c_order(|i| {
            let o = i * stride + base;
            let v =
                self.data.get(o..o + s.size).and_then(|b| f(s, b)).ok_or_else(|| {
                    ErrorKind::Invalid(format!("dtype {:?} is not numeric", s.kind))
                })?;
            out.push(v);
            Ok(())
        })?;
        Ok(out)
    }

    /// Numeric values as f64, in C order (Fortran arrays are transposed logically).
    pub fn to_f64(&self) -> Result<Vec<f64>, ErrorKind> {
        let s = self.scalar()?;
        self.collect(s, 0, s.size, scalar_f64)
    }

    /// Numeric values as f32 (rounded from f64), in C order.
    pub fn to_f32(&self) -> Result<Vec<f32>, ErrorKind> {
        Ok(self.to_f64()?.into_iter().map(|v| v as f32).collect())
    }

    /// Integer (or bool) values as i64, in C order; fails on floats or u64 > i64::MAX.
    pub fn to_i64(&self) -> Result<Vec<i64>, ErrorKind> {
        let s = self.scalar()?;
        self.collect(s, 0, s.size, scalar_i64)
    }

    /// Strings of an `S<n>` / `U<n>` array (trailing NULs removed), in C order.
    pub fn to_strings(&self) -> Result<Vec<String>, ErrorKind> {
        let s = self.scalar()?;
        self.strings(s, 0, s.size)
    }

    fn strings(&self, s: Scalar, base: usize, stride: usize) -> Result<Vec<String>, ErrorKind> {
        let dec = |s: Scalar, b: &[u8]| -> Option<String> {
            match s.kind {
                ScalarKind::Bytes => {
                    let end = b.iter().rposition(|&c| c != 0).map_or(0, |p| p + 1);
                    Some(String::from_utf8_lossy(&b[..end]).into_owned())
                }
                ScalarKind::Unicode => {
                    let cps = b.chunks_exact(4).map(|c| {
                        let a = [c[0], c[1], c[2], c[3]];
                        if s.big_endian {
                            u32::from_be_bytes(a)
                        } else {
                            u32::from_le_bytes(a)
                        }
                    });
                    Some(
                        cps.take_while(|&c| c != 0)
                            .map(|c| char::from_u32(c).unwrap_or('\u{fffd}'))
                            .collect(),
                    )
                }
                _ => None,
            }
        };
        self.collect(s, base, stride, dec)
    }

    fn field(&self, name: &str) -> Result<(Scalar, usize, usize), ErrorKind> {
        let Dtype::Structured(fields) = &self.dtype else {
            return Err(ErrorKind::Invalid(format!(
                "not a structured array (asked for field {name:?})"
            )));
        };
        let f = fields
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| ErrorKind::Invalid(format!("no field {name:?}")))?;
        Ok((f.dtype, f.offset, self.dtype.itemsize()))
    }

    /// A numeric field of a structured array as f64, in C order.
    pub fn field_f64(&self, name: &str) -> Result<Vec<f64>, ErrorKind> {
        let (s, off, stride) = self.field(name)?;
        self.collect(s, off, stride, scalar_f64)
    }

    /// An integer field of a structured array as i64, in C order.
    pub fn field_i64(&self, name: &str) -> Result<Vec<i64>, ErrorKind> {
        let (s, off, stride) = self.field(name)?;
        self.collect(s, off, stride, scalar_i64)
    }

    /// A string field (`S<n>` / `U<n>`) of a structured array, in C order.
    pub fn field_strings(&self, name: &str) -> Result<Vec<String>, ErrorKind> {
        let (s, off, stride) = self.field(name)?;
        self.strings(s, off, stride)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, shape: &str, fortran: bool, data: &[u8], major: u8) -> Vec<u8> {
        let f = if fortran { "True" } else { "False" };
        let mut h = format!("{{'descr': {descr}, 'fortran_order': {f}, 'shape': {shape}, }}");
        let pre = if major == 1 { 10 } else { 12 };
        while (pre + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY".to_vec();
        b.extend([major, 0]);
        if major == 1 {
            b.extend((h.len() as u16).to_le_bytes());
        } else {
            b.extend((h.len() as u32).to_le_bytes());
        }
        b.extend(h.as_bytes());
        b.extend(data);
        b
    }

    #[test]
    fn scalars_orders_and_versions() {
        let l = Limits::default();
        let vals: Vec<u8> =
            [1.5f32, -2.0, 3.25, 4.0, 5.0, 6.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        for major in [1, 2, 3] {
            let a = parse_npy(&npy("'<f4'", "(2, 3)", false, &vals, major), &l).unwrap();
            assert_eq!(a.to_f64().unwrap(), vec![1.5, -2.0, 3.25, 4.0, 5.0, 6.0]);
        }
        // Fortran order: storage is column-major, accessors return C order.
        let a = parse_npy(&npy("'<f4'", "(2, 3)", true, &vals, 1), &l).unwrap();
        assert_eq!(a.to_f64().unwrap(), vec![1.5, 3.25, 5.0, -2.0, 4.0, 6.0]);
        let be: Vec<u8> = [-3i32, 7].iter().flat_map(|v| v.to_be_bytes()).collect();
        assert_eq!(
            parse_npy(&npy("'>i4'", "(2,)", false, &be, 1), &l).unwrap().to_i64().unwrap(),
            vec![-3, 7]
        );
        let h = half::f16::from_f32(0.5).to_le_bytes();
        assert_eq!(
            parse_npy(&npy("'<f2'", "()", false, &h, 1), &l).unwrap().to_f64().unwrap(),
            vec![0.5]
        );
        assert_eq!(
            parse_npy(&npy("'|b1'", "(2,)", false, &[1, 0], 1), &l).unwrap().to_i64().unwrap(),
            vec![1, 0]
        );
        assert_eq!(
            parse_npy(&npy("'|S3'", "(2,)", false, b"ab\0xyz", 1), &l)
                .unwrap()
                .to_strings()
                .unwrap(),
            vec!["ab", "xyz"]
        );
    }

    #[test]
    fn structured() {
        let l = Limits::default();
        let mut data = Vec::new();
        for (s, a, b, score) in [(0i32, 1i32, 2i32, 0.5f32), (3, 4, 5, 1.5)] {
            for v in [s, a, b] {
                data.extend(v.to_le_bytes());
            }
            data.extend(score.to_le_bytes());
        }
        let d = "[('scene_id', '<i4'), ('im1_id', '<i4'), ('im2_id', '<i4'), ('score', '<f4')]";
        let a = parse_npy(&npy(d, "(2,)", false, &data, 1), &l).unwrap();
        assert_eq!(a.field_i64("im2_id").unwrap(), vec![2, 5]);
        assert_eq!(a.field_f64("score").unwrap(), vec![0.5, 1.5]);
        assert!(a.field_i64("nope").is_err());
        assert!(a.to_f64().is_err());
    }

    #[test]
    fn hostile_inputs() {
        let l = Limits::default();
        assert!(matches!(parse_npy(b"PK\x03\x04xxxxxxxx", &l), Err(ErrorKind::BadMagic { .. })));
        assert!(matches!(
            parse_npy(&npy("'|O'", "(2,)", false, &[0; 16], 1), &l),
            Err(ErrorKind::Unsupported(_))
        ));
        assert!(matches!(
            parse_npy(&npy("'<f8'", "(4,)", false, &[0; 31], 1), &l),
            Err(ErrorKind::Truncated { .. })
        ));
        assert!(matches!(
            parse_npy(&npy("'<f8'", "(1000000, 1000000)", false, &[], 1), &l),
            Err(ErrorKind::TooLarge { .. })
        ));
        assert!(matches!(
            parse_npy(&npy("'<f8'", "(-1,)", false, &[], 1), &l),
            Err(ErrorKind::Invalid(_))
        ));
        assert!(parse_npy(&npy("'<c16'", "(1,)", false, &[0; 16], 1), &l).is_err());
        let mut b = npy("'<f4'", "(1,)", false, &[0; 4], 1);
        b.truncate(30);
        assert!(matches!(parse_npy(&b, &l), Err(ErrorKind::Truncated { .. })));
        b[6] = 9;
        assert!(matches!(parse_npy(&b, &l), Err(ErrorKind::Unsupported(_))));
    }
}
