//! A bounds-checked little/big-endian cursor over a byte slice (crate-internal).

use crate::error::ErrorKind;

/// Cursor that never reads past the end and reports what it was reading when it would.
#[derive(Debug, Clone)]
pub(crate) struct ByteReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

macro_rules! le_getter {
    ($name:ident, $t:ty) => {
        pub(crate) fn $name(&mut self, what: &'static str) -> Result<$t, ErrorKind> {
            let b = self.take(std::mem::size_of::<$t>(), what)?;
            let mut a = [0u8; std::mem::size_of::<$t>()];
            a.copy_from_slice(b);
            Ok(<$t>::from_le_bytes(a))
        }
    };
}

impl<'a> ByteReader<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.remaining() == 0
    }

    /// Takes `n` bytes or fails with [`ErrorKind::Truncated`].
    pub(crate) fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], ErrorKind> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(ErrorKind::Truncated {
                what,
                offset: self.pos as u64,
                needed: n as u64,
                available: self.remaining() as u64,
            }),
        }
    }

    /// Checks that `count` items of at least `min_size` bytes each can still be present.
    pub(crate) fn ensure_items(
        &self,
        what: &'static str,
        count: u64,
        min_size: u64,
    ) -> Result<(), ErrorKind> {
        let needed = count.saturating_mul(min_size);
        if needed > self.remaining() as u64 {
            return Err(ErrorKind::Truncated {
                what,
                offset: self.pos as u64,
                needed,
                available: self.remaining() as u64,
            });
        }
        Ok(())
    }

    /// Reads bytes up to (excluding) a NUL terminator, consuming the NUL.
    pub(crate) fn cstr(&mut self, what: &'static str, max: usize) -> Result<&'a [u8], ErrorKind> {
        let rest = &self.buf[self.pos.min(self.buf.len())..];
        let window = &rest[..rest.len().min(max.saturating_add(1))];
        match window.iter().position(|&b| b == 0) {
            Some(n) => {
                let s = &rest[..n];
                self.pos += n + 1;
                Ok(s)
            }
            None if rest.len() > max => {
                Err(ErrorKind::TooLarge { what, got: rest.len() as u64, limit: max as u64 })
            }
            None => Err(ErrorKind::Truncated {
                what,
                offset: self.pos as u64,
                needed: rest.len() as u64 + 1,
                available: rest.len() as u64,
            }),
        }
    }

    le_getter!(u8_, u8);
    le_getter!(u32_le, u32);
    le_getter!(i32_le, i32);
    le_getter!(u64_le, u64);
    le_getter!(f64_le, f64);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_reports_truncation() {
        let mut r = ByteReader::new(&[1, 0, 0, 0, 2]);
        assert_eq!(r.u32_le("a").unwrap(), 1);
        assert!(matches!(r.u32_le("b"), Err(ErrorKind::Truncated { what: "b", offset: 4, .. })));
        assert_eq!(r.u8_("c").unwrap(), 2);
        assert!(r.is_empty());
    }

    #[test]
    fn cstr_bounds() {
        let mut r = ByteReader::new(b"abc\0def");
        assert_eq!(r.cstr("s", 10).unwrap(), b"abc");
        assert!(matches!(r.cstr("s", 10), Err(ErrorKind::Truncated { .. })));
        let mut r = ByteReader::new(b"abcdef\0");
        assert!(matches!(r.cstr("s", 3), Err(ErrorKind::TooLarge { .. })));
    }
}
