//! 16-bit single-channel PNG: depth in millimetres (ARKitScenes `lowres_depth`, WildRGB-D,
//! ScanNet++ renders, DUSt3R outputs) and CO3D's depth PNGs whose 16-bit samples are the
//! **bit patterns** of IEEE float16 values. Samples are big-endian in the file; this module
//! returns them as native `u16` values, unchanged. Interpreting them (millimetres, f16 bits
//! times `scale_adjustment`) is `geloc_core::DepthMap::from_u16` / `from_f16_bits`.

use std::io::Write;
use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::limits::{read_file, Limits};

/// A decoded 16-bit grayscale image, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gray16 {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// `width * height` samples.
    pub data: Vec<u16>,
}

/// Decodes a 16-bit grayscale PNG; any other colour type / bit depth is refused.
pub fn decode_png16(bytes: &[u8], limits: &Limits) -> Result<Gray16, ErrorKind> {
    if bytes.len() < 8 || &bytes[..8] != b"\x89PNG\r\n\x1a\n" {
        let found = String::from_utf8_lossy(&bytes[..bytes.len().min(8)]).into_owned();
        return Err(ErrorKind::BadMagic { expected: "PNG signature", found });
    }
    let budget = usize::try_from(limits.max_array_bytes).unwrap_or(usize::MAX);
    let mut dec = png::Decoder::new_with_limits(bytes, png::Limits { bytes: budget });
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(|e| ErrorKind::decode("PNG", e))?;
    let info = reader.info();
    let (w, h) = (info.width, info.height);
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen {
        return Err(ErrorKind::Unsupported(format!(
            "PNG is {:?} {:?}, expected 16-bit grayscale",
            info.color_type, info.bit_depth
        )));
    }
    limits.check_dim("PNG width", u64::from(w))?;
    limits.check_dim("PNG height", u64::from(h))?;
    let n = limits.array_bytes(&[u64::from(w), u64::from(h)], 2)? as usize;
    let mut buf = vec![0u8; reader.output_buffer_size().max(n)];
    let out = reader.next_frame(&mut buf).map_err(|e| ErrorKind::decode("PNG", e))?;
    let row = out.line_size;
    let mut data = Vec::with_capacity(n / 2);
    for r in 0..h as usize {
        let line = buf
            .get(r * row..r * row + 2 * w as usize)
            .ok_or_else(|| ErrorKind::Invalid("PNG row out of range".into()))?;
        data.extend(line.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])));
    }
    Ok(Gray16 { width: w, height: h, data })
}

/// Reads a 16-bit grayscale PNG file.
pub fn read_png16(path: &Path, limits: &Limits) -> Result<Gray16, FormatError> {
    let bytes = read_file(path, Format::Png16, limits)?;
    decode_png16(&bytes, limits).with_path(path, Format::Png16)
}

/// Encodes a 16-bit grayscale PNG (samples written big-endian, as the format requires).
pub fn encode_png16<W: Write>(w: W, img: &Gray16) -> Result<(), ErrorKind> {
    if img.data.len() as u64 != u64::from(img.width) * u64::from(img.height) {
        return Err(ErrorKind::Invalid(format!(
            "{} samples for {}x{}",
            img.data.len(),
            img.width,
            img.height
        )));
    }
    let mut enc = png::Encoder::new(w, img.width, img.height);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    let mut wr = enc.write_header().map_err(|e| ErrorKind::decode("PNG", e))?;
    let bytes: Vec<u8> = img.data.iter().flat_map(|v| v.to_be_bytes()).collect();
    wr.write_image_data(&bytes).map_err(|e| ErrorKind::decode("PNG", e))?;
    wr.finish().map_err(|e| ErrorKind::decode("PNG", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_mm_and_f16_patterns() {
        let l = Limits::default();
        let mm = Gray16 { width: 3, height: 2, data: vec![0, 1, 999, 1000, 65535, 42] };
        let mut b = Vec::new();
        encode_png16(&mut b, &mm).unwrap();
        let back = decode_png16(&b, &l).unwrap();
        assert_eq!(back, mm);
        let depths = [0.0f32, 0.5, 1.25, 3.0, 100.0];
        let bits: Vec<u16> = depths.iter().map(|&d| half::f16::from_f32(d).to_bits()).collect();
        let img = Gray16 { width: 5, height: 1, data: bits };
        let mut b = Vec::new();
        encode_png16(&mut b, &img).unwrap();
        // The f16 bit patterns survive bit-exactly (including NaN / inf patterns).
        let back = decode_png16(&b, &l).unwrap().data;
        let vals: Vec<f32> = back.iter().map(|&v| f32::from(half::f16::from_bits(v))).collect();
        assert_eq!(vals, depths.to_vec());
        let odd = Gray16 { width: 2, height: 1, data: vec![half::f16::NAN.to_bits(), 0xfc00] };
        let mut b = Vec::new();
        encode_png16(&mut b, &odd).unwrap();
        assert_eq!(decode_png16(&b, &l).unwrap(), odd);
    }

    #[test]
    fn bad_pngs() {
        let l = Limits::default();
        assert!(matches!(decode_png16(b"GIF89a..", &l), Err(ErrorKind::BadMagic { .. })));
        let img = Gray16 { width: 64, height: 64, data: (0..4096).map(|v| v as u16).collect() };
        let mut b = Vec::new();
        encode_png16(&mut b, &img).unwrap();
        for cut in [8, 20, 40, b.len() / 2, b.len() - 13] {
            assert!(decode_png16(&b[..cut], &l).is_err(), "cut {cut}");
        }
        let mut bad = b.clone();
        let n = bad.len();
        bad[n / 2] ^= 0xff; // IDAT CRC mismatch
        assert!(decode_png16(&bad, &l).is_err());
        let tiny = Limits { max_array_bytes: 1000, ..l };
        assert!(decode_png16(&b, &tiny).is_err());
        // 8-bit PNG refused.
        let mut b8 = Vec::new();
        let mut enc = png::Encoder::new(&mut b8, 2, 2);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&[1, 2, 3, 4]).unwrap();
        assert!(matches!(decode_png16(&b8, &l), Err(ErrorKind::Unsupported(_))));
        assert!(
            encode_png16(Vec::new(), &Gray16 { width: 2, height: 2, data: vec![0; 3] }).is_err()
        );
    }
}
