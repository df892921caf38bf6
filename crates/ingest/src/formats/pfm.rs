//! Portable float maps (`.pfm`, BlendedMVS `rendered_depth_maps`): header `Pf` (1 channel) or
//! `PF` (3 channels), `W H`, a scale whose sign gives the byte order (negative =
//! little-endian), one whitespace byte, then `W*H*C` f32 with rows stored **bottom-to-top**.
//! [`parse_pfm`] returns rows top-to-bottom (as image rows are numbered).

use std::io::Write;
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

/// Parses PFM bytes.
pub fn parse_pfm(buf: &[u8], limits: &Limits) -> Result<PfmImage, ErrorKind> {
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
    pos += 1;
    let nbytes = limits.array_bytes(&[width, height, channels as u64], 4)? as usize;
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
            "{} trailing bytes after the {width}x{height}x{channels} data",
            buf.len() - pos - nbytes
        )));
    }
    let little_endian = scale < 0.0;
    let (w, h) = (width as usize, height as usize);
    let row = w * channels;
    let mut out = vec![0f32; w * h * channels];
    // File row 0 is the bottom image row.
    if row > 0 {
        for (dst, src) in out.chunks_exact_mut(row).zip(data.chunks_exact(row * 4).rev()) {
            let pairs = dst.iter_mut().zip(src.chunks_exact(4));
            if little_endian {
                pairs.for_each(|(d, c)| *d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
            } else {
                pairs.for_each(|(d, c)| *d = f32::from_be_bytes([c[0], c[1], c[2], c[3]]));
            }
        }
    }
    Ok(PfmImage { width: w, height: h, channels, scale: scale.abs(), little_endian, data: out })
}

/// Reads a `.pfm` file.
pub fn read_pfm(path: &Path, limits: &Limits) -> Result<PfmImage, FormatError> {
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
}
