//! Encoders of the ScanNet++ iPhone `depth.bin` (scannetpp `iphone/prepare_iphone_data.py`
//! `extract_depth` reads both; datasets.md §2.1): 256 x 192 frames, one per video frame.
//!
//! * [`whole_file`]: the whole file is one raw-deflate stream (zlib `wbits = -15`) of
//!   little-endian float32 metres, frames back to back;
//! * [`per_frame`]: per frame `[u32 LE payload size][payload]`, the payload an LZ4 block (no
//!   size prefix) of little-endian uint16 millimetres, or a raw-deflate stream of float32 metres.
//!
//! The LZ4 block compressor here is a small greedy one (4-byte hash, matches of >= 4 bytes,
//! the last 5 bytes always literals as the format requires); it shares no code with the
//! ingest decoder.

use std::io::Write;

use flate2::write::DeflateEncoder;
use flate2::Compression;

use crate::LayoutError;

/// Frame width.
pub const WIDTH: usize = 256;
/// Frame height.
pub const HEIGHT: usize = 192;

/// How one per-frame payload is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FramePayload {
    /// LZ4 block of uint16 millimetres.
    Lz4Mm,
    /// Raw deflate of float32 metres.
    DeflateF32,
}

fn deflate(bytes: &[u8]) -> Result<Vec<u8>, LayoutError> {
    let mut e = DeflateEncoder::new(Vec::new(), Compression::new(6));
    let enc = |e: std::io::Error| LayoutError::Encode { what: "deflate", detail: e.to_string() };
    e.write_all(bytes).map_err(enc)?;
    e.finish().map_err(enc)
}

fn f32_bytes(frame: &[f32]) -> Vec<u8> {
    frame.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Millimetres of a metre value, rounded (0 for invalid or out-of-range values).
pub fn to_mm(z: f32) -> u16 {
    let v = (f64::from(z) * 1000.0).round();
    if z > 0.0 && v <= 65535.0 {
        v as u16
    } else {
        0
    }
}

/// The whole-file encoding of `frames` (each `WIDTH * HEIGHT` metres).
pub fn whole_file(frames: &[Vec<f32>]) -> Result<Vec<u8>, LayoutError> {
    let raw: Vec<u8> = frames.iter().flat_map(|f| f32_bytes(f)).collect();
    deflate(&raw)
}

/// The per-frame encoding of `frames` with the payload kind of each.
pub fn per_frame(frames: &[(Vec<f32>, FramePayload)]) -> Result<Vec<u8>, LayoutError> {
    let mut out = Vec::new();
    for (f, kind) in frames {
        let payload = match kind {
            FramePayload::Lz4Mm => {
                let mm: Vec<u8> = f.iter().flat_map(|&z| to_mm(z).to_le_bytes()).collect();
                lz4_block(&mm)
            }
            FramePayload::DeflateF32 => deflate(&f32_bytes(f))?,
        };
        out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        out.extend_from_slice(&payload);
    }
    Ok(out)
}

fn push_len(out: &mut Vec<u8>, mut n: usize) {
    while n >= 255 {
        out.push(255);
        n -= 255;
    }
    out.push(n as u8);
}

fn sequence(out: &mut Vec<u8>, lit: &[u8], m: Option<(usize, usize)>) {
    let ml = m.map_or(0, |(_, len)| len - 4);
    let token = ((lit.len().min(15) as u8) << 4) | (ml.min(15) as u8);
    out.push(token);
    if lit.len() >= 15 {
        push_len(out, lit.len() - 15);
    }
    out.extend_from_slice(lit);
    if let Some((off, _)) = m {
        out.extend_from_slice(&(off as u16).to_le_bytes());
        if ml >= 15 {
            push_len(out, ml - 15);
        }
    }
}

/// A greedy LZ4 block compressor.
pub fn lz4_block(src: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut table = vec![usize::MAX; 1 << 12];
    let hash = |i: usize| {
        let v = u32::from_le_bytes([src[i], src[i + 1], src[i + 2], src[i + 3]]);
        (v.wrapping_mul(2_654_435_761) >> 20) as usize
    };
    let (mut i, mut anchor) = (0usize, 0usize);
    // Matches must end at least 5 bytes before the end, and start 12 before it.
    let limit = src.len().saturating_sub(12);
    while i < limit {
        let h = hash(i);
        let cand = table[h];
        table[h] = i;
        if cand != usize::MAX && i - cand <= 65535 && src[cand..cand + 4] == src[i..i + 4] {
            let mut len = 4;
            while i + len < src.len() - 5 && src[cand + len] == src[i + len] {
                len += 1;
            }
            sequence(&mut out, &src[anchor..i], Some((i - cand, len)));
            i += len;
            anchor = i;
        } else {
            i += 1;
        }
    }
    sequence(&mut out, &src[anchor..], None);
    out
}
