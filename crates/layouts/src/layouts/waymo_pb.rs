//! A minimal protobuf *encoder* and TFRecord framing for the Waymo writer, written from the
//! protobuf wire-format specification and TensorFlow's record format; it shares no code with
//! geloc-ingest's reader (which uses prost and the `crc32c` crate) on purpose.
//!
//! Wire format: a field is `key = (number << 3) | wire_type` as a varint, then the value:
//! varint (type 0: int32/int64/enum, negative int32 sign-extended to 10 bytes), 64-bit
//! little-endian (type 1: double), length-delimited (type 2: bytes, strings, sub-messages,
//! packed repeated scalars), 32-bit little-endian (type 5: float). proto2 repeated scalars
//! are unpacked unless the schema says `[packed = true]` (Waymo's `MatrixFloat.data`).
//!
//! TFRecord: `u64 len LE | u32 masked_crc32c(len bytes) | data | u32 masked_crc32c(data)`,
//! mask `rotr(crc, 15) + 0xa282ead8`; CRC32C is the Castagnoli CRC (reflected polynomial
//! 0x82F63B78, init and final xor 0xFFFFFFFF), computed here with a 256-entry table.

/// A message under construction (field bytes in call order).
#[derive(Debug, Default, Clone)]
pub struct Msg {
    buf: Vec<u8>,
}

fn varint(buf: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        buf.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    buf.push(v as u8);
}

impl Msg {
    /// An empty message.
    pub fn new() -> Self {
        Self::default()
    }

    fn key(&mut self, field: u32, wire: u8) {
        varint(&mut self.buf, (u64::from(field) << 3) | u64::from(wire));
    }

    /// An `int32`/`int64`/enum field (negative values take 10 bytes, as protobuf requires).
    pub fn int(&mut self, field: u32, v: i64) -> &mut Self {
        self.key(field, 0);
        varint(&mut self.buf, v as u64);
        self
    }

    /// A `double` field.
    pub fn double(&mut self, field: u32, v: f64) -> &mut Self {
        self.key(field, 1);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// An unpacked `repeated double` (one key per value, proto2's default).
    pub fn doubles(&mut self, field: u32, vs: &[f64]) -> &mut Self {
        for &v in vs {
            self.double(field, v);
        }
        self
    }

    /// An unpacked `repeated int32`.
    pub fn ints(&mut self, field: u32, vs: &[i64]) -> &mut Self {
        for &v in vs {
            self.int(field, v);
        }
        self
    }

    /// A `bytes` / `string` field.
    pub fn bytes(&mut self, field: u32, b: &[u8]) -> &mut Self {
        self.key(field, 2);
        varint(&mut self.buf, b.len() as u64);
        self.buf.extend_from_slice(b);
        self
    }

    /// A sub-message field.
    pub fn msg(&mut self, field: u32, m: &Msg) -> &mut Self {
        self.bytes(field, &m.buf)
    }

    /// A `[packed = true]` `repeated float` field.
    pub fn packed_floats(&mut self, field: u32, vs: &[f32]) -> &mut Self {
        self.key(field, 2);
        varint(&mut self.buf, 4 * vs.len() as u64);
        for v in vs {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
        self
    }

    /// The encoded message.
    pub fn finish(&self) -> Vec<u8> {
        self.buf.clone()
    }
}

const fn crc_table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { (c >> 1) ^ 0x82F6_3B78 } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static CRC_TABLE: [u32; 256] = crc_table();

/// CRC32C (Castagnoli) of `data`.
pub fn crc32c(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c = CRC_TABLE[((c ^ u32::from(b)) & 0xff) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

/// TensorFlow's masked CRC32C.
pub fn masked_crc(data: &[u8]) -> u32 {
    crc32c(data).rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Appends one TFRecord record holding `data` to `out`.
pub fn push_record(out: &mut Vec<u8>, data: &[u8]) {
    let len = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_check_value() {
        // The CRC-32C check value (RFC 3720 B.4 / the CRC catalogue): "123456789".
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
        // 32 zero bytes (RFC 3720 B.4).
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
    }

    #[test]
    fn wire_format_by_hand() {
        // Field 1 varint 150 -> 08 96 01 (the protobuf encoding guide's example).
        assert_eq!(Msg::new().int(1, 150).finish(), vec![0x08, 0x96, 0x01]);
        // Negative int32 -> ten bytes.
        assert_eq!(Msg::new().int(1, -1).finish().len(), 11);
        // Field 2 string "testing" -> 12 07 74 65 73 74 69 6e 67.
        assert_eq!(Msg::new().bytes(2, b"testing").finish()[..2], [0x12, 0x07]);
        // Field 1 double 1.0 -> 09 then 8 LE bytes.
        assert_eq!(Msg::new().double(1, 1.0).finish(), {
            let mut v = vec![0x09];
            v.extend_from_slice(&1.0f64.to_le_bytes());
            v
        });
        // Packed floats: key 0x0a, length 8.
        assert_eq!(Msg::new().packed_floats(1, &[1.0, 2.0]).finish()[..2], [0x0a, 0x08]);
        let mut r = Vec::new();
        push_record(&mut r, b"abc");
        assert_eq!(r.len(), 8 + 4 + 3 + 4);
        assert_eq!(&r[..8], &3u64.to_le_bytes());
    }
}
