//! The RGB policy of the view store and the bounded RGB8 decoder.
//!
//! Policy (docs/VIEW_STORE.md): the adapter's encoded bytes are stored untouched, JPEG or
//! PNG ([`RgbPolicy::Source`], the default): no generation loss, no decode cost at ingest,
//! and the training-shard builder re-encodes at the canonical resolution anyway. With
//! [`RgbPolicy::JpegFromPng`] PNG sources are decoded and re-encoded as baseline JPEG at the
//! given quality (smaller stores; JPEG sources are still stored untouched).

use std::io::Cursor;

use serde::{Deserialize, Serialize};

use crate::formats::image_size::ImageEncoding;

/// Encoding of a stored image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RgbEncoding {
    /// JPEG.
    Jpeg,
    /// PNG.
    Png,
}

impl RgbEncoding {
    /// The name stored in the `rgb_encoding` field.
    pub fn name(self) -> &'static str {
        match self {
            RgbEncoding::Jpeg => "jpeg",
            RgbEncoding::Png => "png",
        }
    }

    /// Parse a stored name.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "jpeg" => Some(RgbEncoding::Jpeg),
            "png" => Some(RgbEncoding::Png),
            _ => None,
        }
    }

    /// From the ingest layer's encoding.
    pub fn from_source(e: ImageEncoding) -> Self {
        match e {
            ImageEncoding::Jpeg => RgbEncoding::Jpeg,
            ImageEncoding::Png => RgbEncoding::Png,
        }
    }

    fn image_format(self) -> image::ImageFormat {
        match self {
            RgbEncoding::Jpeg => image::ImageFormat::Jpeg,
            RgbEncoding::Png => image::ImageFormat::Png,
        }
    }
}

/// What the writer does with the adapter's image bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum RgbPolicy {
    /// Store the source bytes untouched (JPEG or PNG).
    #[default]
    Source,
    /// Re-encode PNG sources as JPEG at `quality` (1..=100); JPEG sources untouched.
    JpegFromPng {
        /// JPEG quality.
        quality: u8,
    },
}

/// A decoded 8-bit RGB image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rgb8 {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

/// Decode `bytes` to RGB8, refusing images of more than `max_pixels` pixels before
/// allocating. Errors are the decoder's message.
pub fn decode_rgb8(bytes: &[u8], enc: RgbEncoding, max_pixels: u64) -> Result<Rgb8, String> {
    let (_, w, h) =
        crate::formats::image_size::image_dimensions(bytes).map_err(|e| e.to_string())?;
    let pixels = u64::from(w) * u64::from(h);
    if pixels > max_pixels {
        return Err(format!("{w}x{h} = {pixels} pixels exceeds the limit {max_pixels}"));
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    // Decoded buffer (up to 16-bit RGBA) plus the RGB8 conversion, with headroom.
    limits.max_alloc = Some(pixels.saturating_mul(16).saturating_add(1 << 20));
    let mut reader = image::ImageReader::with_format(Cursor::new(bytes), enc.image_format());
    reader.limits(limits);
    let img = reader.decode().map_err(|e| e.to_string())?;
    let rgb = img.to_rgb8();
    Ok(Rgb8 { width: rgb.width(), height: rgb.height(), data: rgb.into_raw() })
}

/// Re-encode a decoded image as baseline JPEG at `quality`.
pub fn encode_jpeg(img: &Rgb8, quality: u8) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut enc =
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100));
    enc.encode(&img.data, img.width, img.height, image::ExtendedColorType::Rgb8)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// Encode a decoded image as 8-bit RGB PNG (the undistorted ScanNet++ DSLR images, the codec
/// bound, tests).
pub fn encode_png(img: &Rgb8) -> Result<Vec<u8>, String> {
    // Room for a PNG of half the raw size up front: the encoder appends chunk by chunk, and a
    // vector grown by doubling from empty copies the output several times over and faults in
    // every new buffer (a larger PNG grows this once more).
    let mut out = Vec::with_capacity(img.data.len() / 2 + 4096);
    let enc = image::codecs::png::PngEncoder::new(&mut out);
    image::ImageEncoder::write_image(
        enc,
        &img.data,
        img.width,
        img.height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| e.to_string())?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> Rgb8 {
        let mut data = Vec::new();
        for y in 0..h {
            for x in 0..w {
                data.extend_from_slice(&[(x * 7) as u8, (y * 11) as u8, ((x + y) * 3) as u8]);
            }
        }
        Rgb8 { width: w, height: h, data }
    }

    #[test]
    fn png_round_trip_is_exact_and_jpeg_is_close() {
        let img = gradient(37, 21);
        let png = encode_png(&img).unwrap();
        assert_eq!(decode_rgb8(&png, RgbEncoding::Png, 1 << 20).unwrap(), img);
        let jpg = encode_jpeg(&img, 95).unwrap();
        let back = decode_rgb8(&jpg, RgbEncoding::Jpeg, 1 << 20).unwrap();
        assert_eq!((back.width, back.height), (37, 21));
        let err: f64 =
            img.data.iter().zip(&back.data).map(|(a, b)| f64::from(a.abs_diff(*b))).sum();
        assert!(
            err / (img.data.len() as f64) < 6.0,
            "mean abs error {}",
            err / img.data.len() as f64
        );
    }

    #[test]
    fn pixel_limit_and_garbage_are_errors() {
        let png = encode_png(&gradient(10, 10)).unwrap();
        assert!(decode_rgb8(&png, RgbEncoding::Png, 99).unwrap_err().contains("exceeds the limit"));
        assert!(decode_rgb8(b"not an image", RgbEncoding::Png, 1 << 20).is_err());
        let mut cut = png.clone();
        cut.truncate(png.len() / 2);
        assert!(decode_rgb8(&cut, RgbEncoding::Png, 1 << 20).is_err());
    }
}
