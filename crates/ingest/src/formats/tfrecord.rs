//! TFRecord framing: a stream of records, each
//! `u64 length (LE) | u32 masked_crc32c(length bytes) | data[length] | u32 masked_crc32c(data)`.
//!
//! Both checksums are validated. The mask is TensorFlow's
//! `((crc >> 15) | (crc << 17)) + 0xa282ead8` (wrapping). A record larger than
//! [`Limits::max_record_bytes`] is refused before anything is allocated, and the payload
//! buffer grows only as bytes actually arrive, so a lying length on a short file costs
//! nothing. The reader streams: one record in memory at a time.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{ErrorKind, Format, FormatError};
use crate::limits::Limits;

const MASK_DELTA: u32 = 0xa282_ead8;

/// TensorFlow's masked CRC32C.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    (crc.rotate_right(15)).wrapping_add(MASK_DELTA)
}

/// Streaming reader of TFRecord records.
#[derive(Debug)]
pub struct TfRecordReader<R> {
    inner: R,
    path: PathBuf,
    max_record_bytes: u64,
    index: u64,
    offset: u64,
    done: bool,
}

impl TfRecordReader<BufReader<File>> {
    /// Opens a `.tfrecord` file.
    pub fn open(path: &Path, limits: &Limits) -> Result<Self, FormatError> {
        let f = File::open(path)
            .map_err(|e| FormatError::new(path, Format::TfRecord, ErrorKind::Io(e)))?;
        Ok(Self::new(BufReader::with_capacity(1 << 20, f), path, limits))
    }
}

impl<R: Read> TfRecordReader<R> {
    /// Wraps any reader; `path` names the source in errors.
    pub fn new(inner: R, path: &Path, limits: &Limits) -> Self {
        Self {
            inner,
            path: path.to_path_buf(),
            max_record_bytes: limits.max_record_bytes,
            index: 0,
            offset: 0,
            done: false,
        }
    }

    /// Index of the next record (0-based).
    pub fn record_index(&self) -> u64 {
        self.index
    }

    fn err(&self, kind: ErrorKind) -> FormatError {
        FormatError::new(&self.path, Format::TfRecord, kind)
    }

    /// Reads exactly `buf.len()` bytes; returns how many were read before EOF.
    fn fill(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        let mut n = 0;
        while n < buf.len() {
            match self.inner.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(ErrorKind::Io(e)),
            }
        }
        Ok(n)
    }

    fn read_record(&mut self) -> Result<Option<Vec<u8>>, ErrorKind> {
        let start = self.offset;
        let mut header = [0u8; 12];
        let got = self.fill(&mut header)?;
        if got == 0 {
            return Ok(None);
        }
        if got < 12 {
            return Err(truncated("record header", start, 12, got));
        }
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&header[..8]);
        let mut crc_bytes = [0u8; 4];
        crc_bytes.copy_from_slice(&header[8..]);
        let stored = u32::from_le_bytes(crc_bytes);
        let computed = masked_crc32c(&len_bytes);
        if stored != computed {
            return Err(ErrorKind::Crc {
                index: self.index,
                offset: start,
                field: "length",
                stored,
                computed,
            });
        }
        let len = u64::from_le_bytes(len_bytes);
        Limits::check("record length", len, self.max_record_bytes)?;
        let mut data = Vec::new();
        let got = (&mut self.inner).take(len).read_to_end(&mut data).map_err(ErrorKind::Io)?;
        if (got as u64) < len {
            return Err(truncated("record data", start + 12, len, got));
        }
        let mut tail = [0u8; 4];
        let got = self.fill(&mut tail)?;
        if got < 4 {
            return Err(truncated("record data CRC", start + 12 + len, 4, got));
        }
        let stored = u32::from_le_bytes(tail);
        let computed = masked_crc32c(&data);
        if stored != computed {
            return Err(ErrorKind::Crc {
                index: self.index,
                offset: start,
                field: "data",
                stored,
                computed,
            });
        }
        self.offset = start + 16 + len;
        self.index += 1;
        Ok(Some(data))
    }
}

fn truncated(what: &'static str, offset: u64, needed: u64, got: usize) -> ErrorKind {
    ErrorKind::Truncated { what, offset, needed, available: got as u64 }
}

impl<R: Read> Iterator for TfRecordReader<R> {
    type Item = Result<Vec<u8>, FormatError>;

    /// Yields records; after the first error the iterator ends.
    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.read_record() {
            Ok(Some(r)) => Some(Ok(r)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(kind) => {
                self.done = true;
                Some(Err(self.err(kind)))
            }
        }
    }
}

/// Writes one record with both masked CRCs.
pub fn write_record<W: Write>(w: &mut W, data: &[u8]) -> std::io::Result<()> {
    let len = (data.len() as u64).to_le_bytes();
    w.write_all(&len)?;
    w.write_all(&masked_crc32c(&len).to_le_bytes())?;
    w.write_all(data)?;
    w.write_all(&masked_crc32c(data).to_le_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn records(bytes: &[u8], limits: &Limits) -> Vec<Result<Vec<u8>, FormatError>> {
        TfRecordReader::new(bytes, Path::new("mem.tfrecord"), limits).collect()
    }

    #[test]
    #[allow(clippy::manual_rotate)] // spelled as in TensorFlow's crc32c.h, on purpose
    fn crc32c_known_value_and_mask() {
        // RFC 3720 test vector: CRC32C("123456789") = 0xE3069283.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        let crc = 0xE306_9283u32;
        assert_eq!(
            masked_crc32c(b"123456789"),
            ((crc >> 15) | (crc << 17)).wrapping_add(MASK_DELTA)
        );
    }

    #[test]
    fn round_trip_and_corruption() {
        let l = Limits::default();
        let mut buf = Vec::new();
        for r in [&b"first"[..], b"", b"third record"] {
            write_record(&mut buf, r).unwrap();
        }
        let got: Vec<Vec<u8>> = records(&buf, &l).into_iter().map(|r| r.unwrap()).collect();
        assert_eq!(got, vec![b"first".to_vec(), vec![], b"third record".to_vec()]);

        // Flip one payload byte of record 2 (offset of record 2 = 21 + 16).
        let mut bad = buf.clone();
        bad[21 + 16 + 12 + 3] ^= 0x40;
        let res = records(&bad, &l);
        assert_eq!(res.len(), 3);
        let e = res[2].as_ref().unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Crc { index: 2, field: "data", .. }), "{e}");
        assert!(e.to_string().contains("mem.tfrecord") && e.to_string().contains("record 2"));

        // Flip a length byte: length CRC fails before the length is trusted.
        let mut bad = buf.clone();
        bad[7] = 0x7f;
        let e = records(&bad, &l).remove(0).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Crc { index: 0, field: "length", .. }), "{e}");

        // Truncation at every possible cut inside a record gives a clean error.
        for cut in 1..21 {
            let res = records(&buf[..cut], &l);
            assert_eq!(res.len(), 1, "cut {cut}");
            assert!(matches!(res[0].as_ref().unwrap_err().kind, ErrorKind::Truncated { .. }));
        }
    }

    #[test]
    fn huge_declared_length_is_refused() {
        let len = (1u64 << 60).to_le_bytes();
        let mut buf = len.to_vec();
        buf.extend(masked_crc32c(&len).to_le_bytes());
        buf.extend(b"tiny");
        let e = records(&buf, &Limits::default()).remove(0).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::TooLarge { what: "record length", .. }), "{e}");
        // Within limits but longer than the file: truncated, without allocating the length.
        let small = Limits { max_record_bytes: 1 << 30, ..Limits::default() };
        let len = (1u64 << 29).to_le_bytes();
        let mut buf = len.to_vec();
        buf.extend(masked_crc32c(&len).to_le_bytes());
        buf.extend(b"tiny");
        let e = records(&buf, &small).remove(0).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Truncated { what: "record data", .. }), "{e}");
    }
}
