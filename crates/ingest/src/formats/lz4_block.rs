//! LZ4 *block* decompression (the raw block format, no frame header and no size prefix, as
//! `lz4.block.decompress(data, uncompressed_size=N)` reads it in the ScanNet++ toolkit).
//!
//! A block is a run of sequences: a token byte (high nibble literal length, low nibble match
//! length - 4; 15 means "add the following bytes until one is not 255"), the literals, then a
//! 2-byte little-endian match offset and the match copy (which may overlap its own output);
//! the last sequence has literals only. The output is bounded by the expected size given by
//! the caller: a block that would write more, refers before the start of the output, or ends
//! with a different size is an error, never a panic or an unbounded allocation.

use crate::error::ErrorKind;

/// Decompresses one LZ4 block that must expand to exactly `expected` bytes.
pub fn decompress_block(src: &[u8], expected: usize) -> Result<Vec<u8>, ErrorKind> {
    let bad = |what: &str, at: usize| ErrorKind::Invalid(format!("LZ4 block: {what} at byte {at}"));
    if src.is_empty() {
        return Err(bad("empty block", 0));
    }
    let mut out: Vec<u8> = Vec::with_capacity(expected);
    let mut i = 0usize;
    let byte = |i: usize| src.get(i).copied().ok_or_else(|| bad("unexpected end", i));
    loop {
        let token = byte(i)?;
        i += 1;
        let mut lit = usize::from(token >> 4);
        if lit == 15 {
            loop {
                let b = byte(i)?;
                i += 1;
                lit = lit.checked_add(usize::from(b)).ok_or_else(|| bad("length overflow", i))?;
                if b != 255 {
                    break;
                }
            }
        }
        let end = i.checked_add(lit).filter(|&e| e <= src.len());
        let end = end.ok_or_else(|| bad("literals past the end", i))?;
        if out.len() + lit > expected {
            return Err(bad("output larger than expected", i));
        }
        out.extend_from_slice(&src[i..end]);
        i = end;
        if i == src.len() {
            break;
        }
        let off = usize::from(u16::from_le_bytes([byte(i)?, byte(i + 1)?]));
        i += 2;
        if off == 0 || off > out.len() {
            return Err(bad("match offset out of range", i - 2));
        }
        let mut mlen = usize::from(token & 15);
        if mlen == 15 {
            loop {
                let b = byte(i)?;
                i += 1;
                mlen = mlen.checked_add(usize::from(b)).ok_or_else(|| bad("length overflow", i))?;
                if b != 255 {
                    break;
                }
            }
        }
        mlen += 4;
        if out.len() + mlen > expected {
            return Err(bad("output larger than expected", i));
        }
        let start = out.len() - off;
        for k in 0..mlen {
            let b = out[start + k];
            out.push(b);
        }
    }
    if out.len() != expected {
        return Err(ErrorKind::Invalid(format!(
            "LZ4 block expands to {} bytes, expected {expected}",
            out.len()
        )));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_and_overlapping_match() {
        // "ab" literals, then a match of 6 at offset 2 -> "abababab"; last sequence "c".
        let block = [0x22, b'a', b'b', 0x02, 0x00, 0x10, b'c'];
        assert_eq!(decompress_block(&block, 9).unwrap(), b"ababababc");
        assert!(decompress_block(&block, 8).is_err());
        assert!(decompress_block(&block[..4], 9).is_err());
        assert!(decompress_block(&[0x20, b'a', b'b', 0x05, 0x00, 0x00], 20).is_err());
    }
}
