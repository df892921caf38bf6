//! Allocation bounds shared by every parser of this crate.
//!
//! Untrusted files declare sizes (array shapes, record lengths, element counts). A parser
//! checks each declared size against these limits *before* allocating, and also checks that
//! the bytes actually present can hold what is declared.

use std::io::Read;
use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError};

/// Upper bounds on what a parser will accept or allocate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest whole file read into memory, in bytes.
    pub max_file_bytes: u64,
    /// Largest decoded array (image, depth map, tensor), in bytes.
    pub max_array_bytes: u64,
    /// Largest single dimension of an array or image.
    pub max_dim: u64,
    /// Largest number of items in a list (lines, cameras, points, observations, records).
    pub max_items: u64,
    /// Largest single TFRecord payload, in bytes.
    pub max_record_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_file_bytes: 4 << 30,
            max_array_bytes: 2 << 30,
            max_dim: 1 << 20,
            max_items: 200_000_000,
            max_record_bytes: 512 << 20,
        }
    }
}

impl Limits {
    /// Checks `got <= limit`, naming `what` in the error.
    pub fn check(what: &'static str, got: u64, limit: u64) -> Result<(), ErrorKind> {
        if got > limit {
            Err(ErrorKind::TooLarge { what, got, limit })
        } else {
            Ok(())
        }
    }

    /// Checks an item count against [`Limits::max_items`].
    pub fn check_items(&self, what: &'static str, got: u64) -> Result<(), ErrorKind> {
        Self::check(what, got, self.max_items)
    }

    /// Checks a dimension against [`Limits::max_dim`].
    pub fn check_dim(&self, what: &'static str, got: u64) -> Result<(), ErrorKind> {
        Self::check(what, got, self.max_dim)
    }

    /// Multiplies `dims` and `elem_bytes` with overflow checks and returns the byte size,
    /// checked against [`Limits::max_array_bytes`] and each dim against [`Limits::max_dim`].
    pub fn array_bytes(&self, dims: &[u64], elem_bytes: u64) -> Result<u64, ErrorKind> {
        let mut total = elem_bytes;
        for &d in dims {
            self.check_dim("array dimension", d)?;
            total = total.checked_mul(d).ok_or(ErrorKind::TooLarge {
                what: "array size (overflow)",
                got: u64::MAX,
                limit: self.max_array_bytes,
            })?;
        }
        Self::check("array bytes", total, self.max_array_bytes)?;
        Ok(total)
    }
}

/// Reads a whole file, refusing files larger than [`Limits::max_file_bytes`].
pub fn read_file(path: &Path, format: Format, limits: &Limits) -> Result<Vec<u8>, FormatError> {
    let err = |kind| FormatError::new(path, format, kind);
    let file = std::fs::File::open(path).map_err(|e| err(ErrorKind::Io(e)))?;
    let len = file.metadata().map_err(|e| err(ErrorKind::Io(e)))?.len();
    Limits::check("file size", len, limits.max_file_bytes).map_err(err)?;
    let mut buf = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    // `take` guards against files that grow while being read.
    file.take(limits.max_file_bytes.saturating_add(1))
        .read_to_end(&mut buf)
        .map_err(|e| err(ErrorKind::Io(e)))?;
    Limits::check("file size", buf.len() as u64, limits.max_file_bytes).map_err(err)?;
    Ok(buf)
}

/// Reads a whole file as UTF-8 text, bounded like [`read_file`].
pub fn read_text(path: &Path, format: Format, limits: &Limits) -> Result<String, FormatError> {
    let bytes = read_file(path, format, limits)?;
    String::from_utf8(bytes).map_err(|e| {
        FormatError::new(
            path,
            format,
            ErrorKind::Invalid(format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to())),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_bytes_overflow_and_limits() {
        let l = Limits::default();
        assert_eq!(l.array_bytes(&[2, 3], 4).unwrap(), 24);
        assert!(matches!(
            l.array_bytes(&[1 << 19, 1 << 19, 1 << 19], 8),
            Err(ErrorKind::TooLarge { .. })
        ));
        assert!(matches!(l.array_bytes(&[1 << 21], 1), Err(ErrorKind::TooLarge { .. })));
    }

    #[test]
    fn read_file_refuses_large_and_missing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.bin");
        std::fs::write(&p, [0u8; 100]).unwrap();
        let small = Limits { max_file_bytes: 10, ..Limits::default() };
        let e = read_file(&p, Format::Npy, &small).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::TooLarge { .. }));
        assert!(e.to_string().contains("f.bin"));
        let e = read_file(&dir.path().join("missing"), Format::Npy, &small).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Io(_)));
    }
}
