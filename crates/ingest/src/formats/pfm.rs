//! Portable float maps (`.pfm`, BlendedMVS `rendered_depth_maps`): header `Pf` (1 channel) or
//! `PF` (3 channels), `W H`, a scale whose sign gives the byte order (negative =
//! little-endian), one whitespace byte, then `W*H*C` f32 with rows stored **bottom-to-top**.
//! [`parse_pfm`] returns rows top-to-bottom (as image rows are numbered).

use std::io::{Read, Write};
use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::limits::{read_file, Limits};

/// A decoded PFM image.
#[derive(Debug, Clone, PartialEq)]
pub struct PfmImage {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// 1 (`Pf`) or 3 (`PF`).
    pub channels: usize,
    /// |scale| from the header.
    pub scale: f64,
    /// Whether the file was little-endian (negative scale).
    pub little_endian: bool,
    /// `height * width * channels` values, rows top-to-bottom, channels interleaved.
    pub data: Vec<f32>,
}

/// Splits the next whitespace-delimited ASCII token starting at `*pos`.
fn token<'a>(buf: &'a [u8], pos: &mut usize, what: &'static str) -> Result<&'a str, ErrorKind> {
    while buf.get(*pos).is_some_and(|c| c.is_ascii_whitespace()) {
        *pos += 1;
    }
    let start = *pos;
    while buf.get(*pos).is_some_and(|c| !c.is_ascii_whitespace()) && *pos - start < 64 {
        *pos += 1;
    }
    if start == *pos {
        return Err(ErrorKind::Truncated { what, offset: start as u64, needed: 1, available: 0 });
    }
    std::str::from_utf8(&buf[start..*pos])
        .map_err(|_| ErrorKind::Invalid(format!("{what} is not ASCII")))
}

/// The header fields and where the samples start.
struct Header {
    width: usize,
    height: usize,
    channels: usize,
    scale: f64,
    /// Offset of the first sample byte.
    data_start: usize,
    /// `width * height * channels * 4` (checked against the limits).
    nbytes: usize,
}

/// Parses the header (magic, size, scale and the one terminating whitespace byte).
fn parse_header(buf: &[u8], limits: &Limits) -> Result<Header, ErrorKind> {
    let mut pos = 0;
    let magic = token(buf, &mut pos, "PFM magic")?;
    let channels = match magic {
        "Pf" => 1,
        "PF" => 3,
        m => {
            return Err(ErrorKind::BadMagic {
                expected: "PF or Pf",
                found: m.chars().take(8).collect(),
            })
        }
    };
    let parse_dim = |t: &str| {
        t.parse::<u64>().map_err(|_| ErrorKind::Invalid(format!("bad PFM dimension {t:?}")))
    };
    let width = parse_dim(token(buf, &mut pos, "PFM width")?)?;
    let height = parse_dim(token(buf, &mut pos, "PFM height")?)?;
    let st = token(buf, &mut pos, "PFM scale")?;
    let scale: f64 = st.parse().map_err(|_| ErrorKind::Invalid(format!("bad PFM scale {st:?}")))?;
    if scale == 0.0 || !scale.is_finite() {
        return Err(ErrorKind::Invalid(format!("PFM scale {scale} must be finite and non-zero")));
    }
    // Exactly one whitespace byte separates the header from the data.
    if !buf.get(pos).is_some_and(|c| c.is_ascii_whitespace()) {
        return Err(ErrorKind::Truncated {
            what: "PFM header terminator",
            offset: pos as u64,
            needed: 1,
            available: 0,
        });
    }
    let nbytes = limits.array_bytes(&[width, height, channels as u64], 4)? as usize;
    let (width, height) = (width as usize, height as usize);
    Ok(Header { width, height, channels, scale, data_start: pos + 1, nbytes })
}

/// Decodes file rows (bottom-up, `row` samples each) into `dst` (all rows, top-down):
/// `first` is the file row index of `src`'s first row.
fn put_rows(dst: &mut [f32], row: usize, first: usize, src: &[u8], little_endian: bool) {
    // File row 0 is the bottom image row.
    let rows = dst.chunks_exact_mut(row).rev().skip(first);
    for (d, s) in rows.zip(src.chunks_exact(row * 4)) {
        let pairs = d.iter_mut().zip(s.chunks_exact(4));
        if little_endian {
            pairs.for_each(|(d, c)| *d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
        } else {
            pairs.for_each(|(d, c)| *d = f32::from_be_bytes([c[0], c[1], c[2], c[3]]));
        }
    }
}

impl Header {
    fn image(&self, data: Vec<f32>) -> PfmImage {
        let (width, height, channels) = (self.width, self.height, self.channels);
        PfmImage {
            width,
            height,
            channels,
            scale: self.scale.abs(),
            little_endian: self.scale < 0.0,
            data,
        }
    }
}

/// Parses PFM bytes.
pub fn parse_pfm(buf: &[u8], limits: &Limits) -> Result<PfmImage, ErrorKind> {
    let h = parse_header(buf, limits)?;
    let (pos, nbytes) = (h.data_start, h.nbytes);
    let data = buf.get(pos..pos + nbytes).ok_or(ErrorKind::Truncated {
        what: "PFM data",
        offset: pos as u64,
        needed: nbytes as u64,
        available: buf.len().saturating_sub(pos) as u64,
    })?;
    // Like LMB's reference reader (`np.fromfile` + `reshape`): the data fills the file exactly,
    // so a header declaring too few rows is an error, not a silent crop.
    if buf.len() > pos + nbytes {
        return Err(ErrorKind::Invalid(format!(
            "{} trailing bytes after the {}x{}x{} data",
            buf.len() - pos - nbytes,
            h.width,
            h.height,
            h.channels
        )));
    }
    let row = h.width * h.channels;
    let mut out = vec![0f32; h.height * row];
    if row > 0 {
        put_rows(&mut out, row, 0, data, h.scale < 0.0);
    }
    Ok(h.image(out))
}

/// Bytes read for the header before the samples are streamed (a longer header, e.g. one
/// padded with whitespace, takes the whole-file path).
const HEAD_BYTES: usize = 4096;
/// Bytes of samples decoded per read when streaming.
const CHUNK_BYTES: usize = 1 << 16;

/// Where a raw-sample file's samples are: `len` bytes from offset `start` to the end of the
/// file, handed out in pieces of whole `unit`s (e.g. rows).
pub(crate) struct Samples {
    /// Offset of the first sample byte.
    pub start: usize,
    /// Sample bytes (the rest of the file).
    pub len: usize,
    /// Piece granularity in bytes (> 0, divides `len`).
    pub unit: usize,
}

/// Reads `buf.len()` bytes unless the file ends first; returns how many were read.
fn read_full(file: &mut std::fs::File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Streams a file made of a short header and raw samples (PFM, `.float3`) without holding
/// the whole file in memory: `header` parses the first bytes into `P` and the sample layout;
/// once that layout is checked against the file's size, `init` makes the decoder state `H`
/// (which owns the output) and `put(state, offset, bytes)` gets the samples
/// in file order, in pieces of whole units starting at unit `offset`, read through a small
/// buffer. `None` when `header` refuses, the samples do not end exactly at the end of the
/// file, the file is over the size limit, or on an I/O error or a file changing while read:
/// callers then read the whole file and report through their byte parser, so both paths give
/// the same result.
pub(crate) fn stream_samples<P, H>(
    path: &Path,
    limits: &Limits,
    header: impl FnOnce(&[u8]) -> Option<(P, Samples)>,
    init: impl FnOnce(&P) -> H,
    mut put: impl FnMut(&mut H, usize, &[u8]),
) -> Option<(P, H)> {
    let mut file = std::fs::File::open(path).ok()?;
    let file_len = file.metadata().ok()?.len();
    if file_len > limits.max_file_bytes {
        return None;
    }
    let mut head = [0u8; HEAD_BYTES];
    let n = read_full(&mut file, &mut head).ok()?;
    let (parsed, s) = header(&head[..n])?;
    if s.unit == 0 || s.len % s.unit != 0 || file_len != (s.start + s.len) as u64 {
        return None;
    }
    let mut state = init(&parsed);
    // Samples already in `head`, completed to whole units from the file.
    let mut carry = head.get(s.start..n)?;
    let units = s.len / s.unit;
    let per_chunk = (CHUNK_BYTES / s.unit).max(1);
    let mut buf = vec![0u8; per_chunk.min(units) * s.unit];
    let mut done = 0;
    while done < units {
        let k = per_chunk.min(units - done);
        let chunk = &mut buf[..k * s.unit];
        let c = carry.len().min(chunk.len());
        chunk[..c].copy_from_slice(&carry[..c]);
        carry = &carry[c..];
        if read_full(&mut file, &mut chunk[c..]).ok()? != chunk.len() - c {
            return None;
        }
        put(&mut state, done, chunk);
        done += k;
    }
    // The file must end here (it may have grown since its size was taken).
    if !carry.is_empty() || read_full(&mut file, &mut [0u8; 1]).ok()? != 0 {
        return None;
    }
    Some((parsed, state))
}

/// Reads a `.pfm` file.
///
/// The rows are decoded from the file in chunks straight into the output
/// (`stream_samples`); anything unusual (an error, a long header) re-reads the whole file
/// and goes through [`parse_pfm`], which gives the same result.
pub fn read_pfm(path: &Path, limits: &Limits) -> Result<PfmImage, FormatError> {
    let header = |head: &[u8]| {
        let h = parse_header(head, limits).ok()?;
        let s = Samples { start: h.data_start, len: h.nbytes, unit: h.width * h.channels * 4 };
        Some((h, s))
    };
    let init = |h: &Header| (h.width * h.channels, h.scale < 0.0, vec![0f32; h.nbytes / 4]);
    let put = |(row, le, out): &mut (usize, bool, Vec<f32>), first: usize, bytes: &[u8]| {
        put_rows(out, *row, first, bytes, *le);
    };
    if let Some((h, (_, _, out))) = stream_samples(path, limits, header, init, put) {
        return Ok(h.image(out));
    }
    let buf = read_file(path, Format::Pfm, limits)?;
    parse_pfm(&buf, limits).with_path(path, Format::Pfm)
}

/// Writes a PFM (rows given top-to-bottom, written bottom-to-top), little-endian if asked.
pub fn write_pfm<W: Write>(w: &mut W, img: &PfmImage) -> std::io::Result<()> {
    let magic = if img.channels == 3 { "PF" } else { "Pf" };
    let scale = if img.little_endian { -img.scale.abs() } else { img.scale.abs() };
    // `%f`-style scale, as the common Python writers print it.
    write!(w, "{magic}\n{} {}\n{scale:.6}\n", img.width, img.height)?;
    let row = img.width * img.channels;
    for r in (0..img.height).rev() {
        for v in img.data.get(r * row..(r + 1) * row).unwrap_or(&[]) {
            w.write_all(&if img.little_endian { v.to_le_bytes() } else { v.to_be_bytes() })?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(channels: usize, little_endian: bool) -> PfmImage {
        let (width, height) = (3, 2);
        let data = (0..width * height * channels).map(|i| i as f32 * 0.5 - 1.0).collect();
        PfmImage { width, height, channels, scale: 1.0, little_endian, data }
    }

    #[test]
    fn both_endiannesses_grey_and_colour_bottom_up() {
        for ch in [1, 3] {
            for le in [true, false] {
                let im = img(ch, le);
                let mut b = Vec::new();
                write_pfm(&mut b, &im).unwrap();
                assert_eq!(parse_pfm(&b, &Limits::default()).unwrap(), im);
            }
        }
        // Hand-built grey little-endian 2x2: file rows bottom-up [3,4] then [1,2].
        let mut b = b"Pf\n2 2\n-1.0\n".to_vec();
        for v in [3.0f32, 4.0, 1.0, 2.0] {
            b.extend(v.to_le_bytes());
        }
        assert_eq!(parse_pfm(&b, &Limits::default()).unwrap().data, vec![1.0, 2.0, 3.0, 4.0]);
        // Same values big-endian with a positive scale.
        let mut b = b"Pf\n2 2\n1.0\n".to_vec();
        for v in [3.0f32, 4.0, 1.0, 2.0] {
            b.extend(v.to_be_bytes());
        }
        assert_eq!(parse_pfm(&b, &Limits::default()).unwrap().data, vec![1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn hostile_headers() {
        let l = Limits::default();
        assert!(matches!(parse_pfm(b"P6\n2 2\n255\n", &l), Err(ErrorKind::BadMagic { .. })));
        assert!(matches!(
            parse_pfm(b"Pf\n2 2\n-1.0\n\0\0\0", &l),
            Err(ErrorKind::Truncated { .. })
        ));
        assert!(matches!(
            parse_pfm(b"Pf\n100000000 100000000\n-1\n", &l),
            Err(ErrorKind::TooLarge { .. })
        ));
        assert!(parse_pfm(b"Pf\n-2 2\n-1\n", &l).is_err());
        assert!(parse_pfm(b"Pf\n2 2\n0\n", &l).is_err());
        assert!(parse_pfm(b"Pf\n2 2\n-1", &l).is_err());
        assert!(parse_pfm(b"", &l).is_err());
    }

    #[test]
    fn streamed_file_reads_match_the_byte_parser() {
        let dir = tempfile::tempdir().unwrap();
        let l = Limits::default();
        // Several chunks of rows (a 700-wide colour row is 8400 bytes), a single-row chunk,
        // both byte orders, and a header padded past the streamed head (whole-file path).
        for (w, h, ch, le, pad) in [
            (700, 40, 3, true, 0),
            (700, 40, 1, false, 0),
            (20_000, 3, 1, true, 0),
            (5, 4, 1, true, 5000),
            (0, 3, 1, true, 0),
        ] {
            let data = (0..w * h * ch).map(|i| (i as f32).sin() * 1e3).collect();
            let im =
                PfmImage { width: w, height: h, channels: ch, scale: 1.0, little_endian: le, data };
            let mut b = Vec::new();
            write_pfm(&mut b, &im).unwrap();
            if pad > 0 {
                b.splice(2..3, std::iter::repeat_n(b' ', pad));
            }
            let p = dir.path().join("x.pfm");
            std::fs::write(&p, &b).unwrap();
            assert_eq!(read_pfm(&p, &l).unwrap(), parse_pfm(&b, &l).unwrap());
            assert_eq!(read_pfm(&p, &l).unwrap(), im);
            // Truncated and extended copies fail as the byte parser does.
            for bad in [&b[..b.len() - 1], &[b.as_slice(), &[0u8]].concat()[..]] {
                std::fs::write(&p, bad).unwrap();
                let (e, want) = (read_pfm(&p, &l).unwrap_err(), parse_pfm(bad, &l).unwrap_err());
                assert!(e.to_string().contains(&want.to_string()), "{e} / {want}");
            }
        }
    }
}
