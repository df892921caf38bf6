//! Byte-level constants and the fixed header and footer of a shard (docs/FORMAT.md 3 and 7).

/// Magic at offset 0.
pub const MAGIC: &[u8; 8] = b"GELOCSHD";
/// Magic in the last 8 bytes.
pub const END_MAGIC: &[u8; 8] = b"GSHDEND1";
/// Major version written and read.
pub const MAJOR: u16 = 1;
/// Minor version written.
pub const MINOR: u16 = 0;
/// Header length.
pub const HEADER_LEN: u64 = 64;
/// Footer length.
pub const FOOTER_LEN: u64 = 64;
/// Bytes per index entry.
pub const INDEX_ENTRY_LEN: u64 = 40;
/// File extension of shard files.
pub const SHARD_EXT: &str = "gshd";

/// Round up to a multiple of 8 (saturating).
pub fn align8(x: u64) -> u64 {
    x.saturating_add(7) & !7
}

/// Round up to a multiple of 64 (saturating).
pub fn align64(x: u64) -> u64 {
    x.saturating_add(63) & !63
}

/// Little-endian `u64` at `off`, or `None` past the end.
pub(crate) fn le_u64(b: &[u8], off: u64) -> Option<u64> {
    let off = usize::try_from(off).ok()?;
    let s = b.get(off..off.checked_add(8)?)?;
    Some(u64::from_le_bytes(s.try_into().ok()?))
}

/// Little-endian `u32` at `off`.
pub(crate) fn le_u32(b: &[u8], off: u64) -> Option<u32> {
    let off = usize::try_from(off).ok()?;
    let s = b.get(off..off.checked_add(4)?)?;
    Some(u32::from_le_bytes(s.try_into().ok()?))
}

/// Little-endian `u16` at `off`.
pub(crate) fn le_u16(b: &[u8], off: u64) -> Option<u16> {
    let off = usize::try_from(off).ok()?;
    let s = b.get(off..off.checked_add(2)?)?;
    Some(u16::from_le_bytes(s.try_into().ok()?))
}

/// Slice `[off, off + len)` of `b`, or `None` if it is not inside.
pub(crate) fn slice(b: &[u8], off: u64, len: u64) -> Option<&[u8]> {
    let start = usize::try_from(off).ok()?;
    let end = usize::try_from(off.checked_add(len)?).ok()?;
    b.get(start..end)
}

/// The 64-byte header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Major version.
    pub major: u16,
    /// Minor version.
    pub minor: u16,
    /// Flags (0 in 1.x).
    pub flags: u64,
    /// Schema JSON length.
    pub schema_len: u64,
    /// Start of the records.
    pub data_offset: u64,
}

impl Header {
    /// Header for a schema JSON of `schema_len` bytes.
    pub fn new(schema_len: u64) -> Self {
        Header {
            major: MAJOR,
            minor: MINOR,
            flags: 0,
            schema_len,
            data_offset: align64(HEADER_LEN + schema_len),
        }
    }

    /// Encode with its checksum.
    pub fn encode(&self) -> [u8; 64] {
        let mut b = [0u8; 64];
        b[0..8].copy_from_slice(MAGIC);
        b[8..10].copy_from_slice(&self.major.to_le_bytes());
        b[10..12].copy_from_slice(&self.minor.to_le_bytes());
        b[12..16].copy_from_slice(&(HEADER_LEN as u32).to_le_bytes());
        b[16..24].copy_from_slice(&self.flags.to_le_bytes());
        b[24..32].copy_from_slice(&HEADER_LEN.to_le_bytes());
        b[32..40].copy_from_slice(&self.schema_len.to_le_bytes());
        b[40..48].copy_from_slice(&self.data_offset.to_le_bytes());
        let h = crate::hash::xxh3_64(&b[0..56]);
        b[56..64].copy_from_slice(&h.to_le_bytes());
        b
    }
}

/// The 64-byte footer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Footer {
    /// Number of records.
    pub record_count: u64,
    /// Start of the index (end of the records).
    pub index_offset: u64,
    /// Start of the key order table.
    pub order_offset: u64,
    /// Start of the key bytes.
    pub keys_offset: u64,
    /// Unpadded key bytes.
    pub keys_len: u64,
    /// Total file length.
    pub file_len: u64,
    /// Digest of header, schema, index, order, keys and footer bytes 0..48.
    pub meta_xxh3: u64,
}

impl Footer {
    /// Encode the footer (with `meta_xxh3` as stored in `self`).
    pub fn encode(&self) -> [u8; 64] {
        let mut b = [0u8; 64];
        let vals = [
            self.record_count,
            self.index_offset,
            self.order_offset,
            self.keys_offset,
            self.keys_len,
            self.file_len,
            self.meta_xxh3,
        ];
        for (i, v) in vals.iter().enumerate() {
            b[i * 8..i * 8 + 8].copy_from_slice(&v.to_le_bytes());
        }
        b[56..64].copy_from_slice(END_MAGIC);
        b
    }

    /// Decode the last 64 bytes of a file (`None` if `b` is not 64 bytes).
    pub fn decode(b: &[u8]) -> Option<Self> {
        if b.len() != 64 {
            return None;
        }
        Some(Footer {
            record_count: le_u64(b, 0)?,
            index_offset: le_u64(b, 8)?,
            order_offset: le_u64(b, 16)?,
            keys_offset: le_u64(b, 24)?,
            keys_len: le_u64(b, 32)?,
            file_len: le_u64(b, 40)?,
            meta_xxh3: le_u64(b, 48)?,
        })
    }
}
