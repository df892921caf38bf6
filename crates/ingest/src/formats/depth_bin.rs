//! ScanNet++ iPhone `depth.bin` (LiDAR depth, 256 x 192 per frame, one frame per video frame),
//! in the two encodings the toolkit's `iphone/prepare_iphone_data.py::extract_depth` reads:
//!
//! * **whole-file**: the entire file is one raw-deflate stream (zlib `wbits = -15`, no zlib
//!   header) of `N x 192 x 256` little-endian float32 **metres**;
//! * **per-frame**: frames back to back, each `[u32 LE size][size bytes]`, the payload either an
//!   LZ4 block of `192 x 256` little-endian uint16 **millimetres** (tried first, as the toolkit
//!   does) or a raw-deflate stream of `192 x 256` float32 metres.
//!
//! Frame `k` of the file is video frame `k`, i.e. `iphone/rgb/frame_{k:06}.jpg`.
//! Values are returned in metres as f32: millimetres times 0.001, float32 as stored (the
//! toolkit's PNG extraction truncates float metres to whole millimetres; this reader does not).
//!
//! Encoding detection: a file whose `[size][payload]` chain (every size > 0) ends exactly at
//! the end of the file is per-frame; anything else is read as whole-file deflate, whose
//! inflated length must be a positive multiple of one frame (`192 * 256 * 4` bytes). (The
//! toolkit tries whole-file inflation first and falls back to per-frame on any exception; the
//! chain test gives the same answer on valid files without inflating a per-frame file.)
//! Only the requested frames are kept in memory; the whole file is read (bounded by
//! [`Limits::max_file_bytes`]), a whole-file stream is inflated once, streaming, and the frame
//! count is bounded by [`Limits::max_items`].

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::lz4_block::decompress_block;
use crate::limits::{read_file, Limits};

/// Width of an iPhone depth frame (fixed by the toolkit).
pub const DEPTH_WIDTH: usize = 256;
/// Height of an iPhone depth frame.
pub const DEPTH_HEIGHT: usize = 192;
const PIXELS: usize = DEPTH_WIDTH * DEPTH_HEIGHT;

/// How a `depth.bin` is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthBinEncoding {
    /// One raw-deflate stream of float32 metres.
    WholeDeflateF32,
    /// Size-prefixed frames (LZ4 uint16 mm or raw-deflate float32 m each).
    PerFrame,
}

/// The encoding of one per-frame payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameEncoding {
    /// LZ4 block of uint16 millimetres.
    Lz4U16Mm,
    /// Raw deflate of float32 metres.
    DeflateF32M,
}

/// The requested frames of a `depth.bin`.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthBin {
    /// File encoding.
    pub encoding: DepthBinEncoding,
    /// Number of frames in the file.
    pub frame_count: usize,
    /// Requested frames that exist: index -> (payload encoding, `192 * 256` metres, row-major).
    /// Whole-file frames report [`FrameEncoding::DeflateF32M`].
    pub frames: BTreeMap<usize, (FrameEncoding, Vec<f32>)>,
}

/// Reads the frames `wanted` (video frame indices) of a `depth.bin`.
pub fn read_depth_bin(
    path: &Path,
    wanted: &[usize],
    limits: &Limits,
) -> Result<DepthBin, FormatError> {
    let bytes = read_file(path, Format::DepthBin, limits)?;
    parse_depth_bin(&bytes, wanted, limits).with_path(path, Format::DepthBin)
}

/// Parses `depth.bin` bytes, keeping the frames in `wanted`.
pub fn parse_depth_bin(
    bytes: &[u8],
    wanted: &[usize],
    limits: &Limits,
) -> Result<DepthBin, ErrorKind> {
    if bytes.is_empty() {
        return Err(ErrorKind::Invalid("empty depth.bin".into()));
    }
    match frame_chain(bytes, limits)? {
        Some(chain) => per_frame(bytes, &chain, wanted),
        None => whole_file(bytes, wanted, limits),
    }
}

/// The `(offset, size)` payloads when the bytes form an exact per-frame chain.
fn frame_chain(bytes: &[u8], limits: &Limits) -> Result<Option<Vec<(usize, usize)>>, ErrorKind> {
    let mut chain = Vec::new();
    let mut pos = 0usize;
    while pos < bytes.len() {
        let Some(h) = bytes.get(pos..pos + 4) else { return Ok(None) };
        let size = u32::from_le_bytes([h[0], h[1], h[2], h[3]]) as usize;
        let start = pos + 4;
        match start.checked_add(size) {
            Some(end) if size > 0 && end <= bytes.len() => {
                chain.push((start, size));
                limits.check_items("depth.bin frames", chain.len() as u64)?;
                pos = end;
            }
            _ => return Ok(None),
        }
    }
    Ok(Some(chain))
}

fn per_frame(
    bytes: &[u8],
    chain: &[(usize, usize)],
    wanted: &[usize],
) -> Result<DepthBin, ErrorKind> {
    let mut frames = BTreeMap::new();
    for &k in wanted {
        let Some(&(off, size)) = chain.get(k) else { continue };
        let payload = &bytes[off..off + size];
        let frame = match decompress_block(payload, PIXELS * 2) {
            Ok(raw) => (
                FrameEncoding::Lz4U16Mm,
                raw.chunks_exact(2)
                    .map(|c| (f64::from(u16::from_le_bytes([c[0], c[1]])) * 1e-3) as f32)
                    .collect(),
            ),
            Err(lz4_err) => {
                let raw = inflate_exact(payload, PIXELS * 4).map_err(|e| {
                    ErrorKind::Invalid(format!(
                        "frame {k} (offset {off}, {size} bytes) is neither an LZ4 block of \
                         uint16 mm ({lz4_err}) nor raw deflate of float32 m ({e})"
                    ))
                })?;
                (FrameEncoding::DeflateF32M, f32s(&raw))
            }
        };
        frames.insert(k, frame);
    }
    Ok(DepthBin { encoding: DepthBinEncoding::PerFrame, frame_count: chain.len(), frames })
}

fn whole_file(bytes: &[u8], wanted: &[usize], limits: &Limits) -> Result<DepthBin, ErrorKind> {
    let mut dec = flate2::read::DeflateDecoder::new(bytes);
    let mut frames = BTreeMap::new();
    let mut buf = vec![0u8; PIXELS * 4];
    let mut count = 0usize;
    loop {
        let got = read_full(&mut dec, &mut buf)?;
        if got == 0 {
            break;
        }
        if got < buf.len() {
            return Err(ErrorKind::Invalid(format!(
                "whole-file depth.bin inflates to {} bytes, not a multiple of one 256x192 \
                 float32 frame ({} bytes)",
                count * buf.len() + got,
                buf.len()
            )));
        }
        if wanted.contains(&count) {
            frames.insert(count, (FrameEncoding::DeflateF32M, f32s(&buf)));
        }
        count += 1;
        limits.check_items("depth.bin frames", count as u64)?;
    }
    if count == 0 {
        return Err(ErrorKind::Invalid("whole-file depth.bin inflates to no frame".into()));
    }
    Ok(DepthBin { encoding: DepthBinEncoding::WholeDeflateF32, frame_count: count, frames })
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> Result<usize, ErrorKind> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) => return Err(ErrorKind::decode("deflate", e)),
        }
    }
    Ok(n)
}

/// Inflates a raw-deflate payload that must expand to exactly `expected` bytes.
fn inflate_exact(payload: &[u8], expected: usize) -> Result<Vec<u8>, ErrorKind> {
    let mut out = Vec::with_capacity(expected);
    let mut dec = flate2::read::DeflateDecoder::new(payload).take(expected as u64 + 1);
    dec.read_to_end(&mut out).map_err(|e| ErrorKind::decode("deflate", e))?;
    if out.len() != expected {
        return Err(ErrorKind::Invalid(format!(
            "inflates to {} bytes, expected {expected}",
            out.len()
        )));
    }
    Ok(out)
}

fn f32s(raw: &[u8]) -> Vec<f32> {
    raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}
