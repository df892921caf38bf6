//! Encoding and pixel size of a JPEG or PNG from its header bytes, without decoding pixels
//! (bounded scan of the JPEG marker segments; never panics on hostile bytes).

use crate::error::ErrorKind;

/// Compressed image encodings the ingest layer passes through.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ImageEncoding {
    /// JPEG (JFIF / EXIF).
    Jpeg,
    /// PNG.
    Png,
}

/// Returns the encoding and `(width, height)` read from the header.
pub fn image_dimensions(bytes: &[u8]) -> Result<(ImageEncoding, u32, u32), ErrorKind> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        let ihdr = bytes.get(12..24).ok_or(ErrorKind::Truncated {
            what: "PNG IHDR",
            offset: 12,
            needed: 12,
            available: bytes.len().saturating_sub(12) as u64,
        })?;
        if &ihdr[..4] != b"IHDR" {
            return Err(ErrorKind::Invalid("PNG does not start with IHDR".into()));
        }
        let w = u32::from_be_bytes([ihdr[4], ihdr[5], ihdr[6], ihdr[7]]);
        let h = u32::from_be_bytes([ihdr[8], ihdr[9], ihdr[10], ihdr[11]]);
        return Ok((ImageEncoding::Png, w, h));
    }
    if !bytes.starts_with(&[0xff, 0xd8]) {
        let found = String::from_utf8_lossy(&bytes[..bytes.len().min(4)]).into_owned();
        return Err(ErrorKind::BadMagic { expected: "JPEG (ff d8) or PNG", found });
    }
    let mut i = 2usize;
    // Walk marker segments until a start-of-frame marker.
    for _ in 0..10_000 {
        let seg = bytes.get(i..i + 4).ok_or(ErrorKind::Truncated {
            what: "JPEG marker",
            offset: i as u64,
            needed: 4,
            available: bytes.len().saturating_sub(i) as u64,
        })?;
        if seg[0] != 0xff {
            return Err(ErrorKind::Invalid(format!("JPEG: expected a marker at byte {i}")));
        }
        let marker = seg[1];
        if marker == 0xff {
            i += 1; // fill byte
            continue;
        }
        let len = usize::from(u16::from_be_bytes([seg[2], seg[3]]));
        let is_sof = matches!(marker, 0xc0..=0xcf) && !matches!(marker, 0xc4 | 0xc8 | 0xcc);
        if is_sof {
            let sof = bytes.get(i + 4..i + 9).ok_or(ErrorKind::Truncated {
                what: "JPEG SOF",
                offset: i as u64 + 4,
                needed: 5,
                available: bytes.len().saturating_sub(i + 4) as u64,
            })?;
            let h = u32::from(u16::from_be_bytes([sof[1], sof[2]]));
            let w = u32::from(u16::from_be_bytes([sof[3], sof[4]]));
            return Ok((ImageEncoding::Jpeg, w, h));
        }
        if marker == 0xd9 || marker == 0xda || len < 2 {
            return Err(ErrorKind::Invalid("JPEG: no frame header before the scan".into()));
        }
        i += 2 + len;
    }
    Err(ErrorKind::Invalid("JPEG: too many marker segments".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_and_bad_headers() {
        let mut b = Vec::new();
        let mut enc = png::Encoder::new(&mut b, 7, 5);
        enc.set_color(png::ColorType::Grayscale);
        enc.write_header().unwrap().write_image_data(&[0; 35]).unwrap();
        assert_eq!(image_dimensions(&b).unwrap(), (ImageEncoding::Png, 7, 5));
        assert!(image_dimensions(&b[..20]).is_err());
        assert!(matches!(image_dimensions(b"GIF8"), Err(ErrorKind::BadMagic { .. })));
        assert!(image_dimensions(&[0xff, 0xd8, 0xff]).is_err());
        assert!(image_dimensions(&[0xff, 0xd8, 0xff, 0xe0, 0x00, 0x10, 0, 0]).is_err());
        assert!(image_dimensions(&[0xff, 0xd8, 0xff, 0xda, 0x00, 0x02]).is_err());
        // Minimal SOF0 segment.
        let j = [0xff, 0xd8, 0xff, 0xc0, 0x00, 0x11, 0x08, 0x01, 0xe0, 0x02, 0x80, 0x03];
        assert_eq!(image_dimensions(&j).unwrap(), (ImageEncoding::Jpeg, 640, 480));
    }
}
