//! The JPEG codec of training shards: encoding a canonical image with explicit settings
//! (quality, chroma subsampling; `jpeg-encoder`, scalar code so the bytes do not depend on the
//! CPU) and decoding a stored image straight into a caller's buffer (`zune-jpeg`, its SIMD
//! paths chosen at run time), with the expected size checked from the header before any
//! pixel is decoded.

use std::fmt;
use std::str::FromStr;

use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;

/// Chroma subsampling of an encoded image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Subsampling {
    /// Full-resolution chroma (what the `image` crate's encoder writes).
    S444,
    /// Chroma at half resolution in both directions, box-averaged (libjpeg's and PIL's
    /// default; what dataset JPEGs use). Default: half the coefficients to decode.
    #[default]
    S420,
}

impl Subsampling {
    /// The conventional name, `"4:4:4"` or `"4:2:0"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::S444 => "4:4:4",
            Self::S420 => "4:2:0",
        }
    }
}

impl fmt::Display for Subsampling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Subsampling {
    type Err = JpegError;
    fn from_str(s: &str) -> Result<Self, JpegError> {
        match s {
            "4:4:4" | "444" => Ok(Self::S444),
            "4:2:0" | "420" => Ok(Self::S420),
            _ => Err(JpegError::Settings(format!(
                "chroma subsampling {s:?}: expected 4:4:4 or 4:2:0"
            ))),
        }
    }
}

/// How canonical images are encoded (recorded per view in the `meta` field).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct JpegSettings {
    /// Quality 1..=100 (libjpeg quantisation-table scaling).
    pub quality: u8,
    /// Chroma subsampling.
    pub subsampling: Subsampling,
}

impl Default for JpegSettings {
    /// Quality 90, 4:2:0: what DUSt3R's MegaDepth preprocessing writes (PIL, `quality=90`),
    /// chosen by measurement (docs/TRAINING_SHARDS.md, section 7).
    fn default() -> Self {
        Self { quality: 90, subsampling: Subsampling::S420 }
    }
}

/// A JPEG encoding or decoding failure (callers add the shard and record).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum JpegError {
    /// Settings out of range.
    #[error("JPEG settings: {0}")]
    Settings(String),
    /// The encoder failed.
    #[error("encoding a {width}x{height} image: {detail}")]
    Encode {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Encoder message.
        detail: String,
    },
    /// The stream is not a decodable JPEG.
    #[error("decoding: {0}")]
    Decode(String),
    /// The stream decodes to another size or colour layout than expected.
    #[error("image is {got}, expected {want}")]
    Shape {
        /// What the header says.
        got: String,
        /// What the caller expected.
        want: String,
    },
}

impl JpegSettings {
    /// Check the quality range.
    pub fn validate(&self) -> Result<(), JpegError> {
        if (1..=100).contains(&self.quality) {
            Ok(())
        } else {
            Err(JpegError::Settings(format!("quality {} not in 1..=100", self.quality)))
        }
    }
}

/// Encode a row-major RGB `width x height x 3` image as a baseline JFIF JPEG.
pub fn encode_rgb(
    rgb: &[u8],
    width: usize,
    height: usize,
    settings: &JpegSettings,
) -> Result<Vec<u8>, JpegError> {
    settings.validate()?;
    let enc_err = |detail: String| JpegError::Encode { width, height, detail };
    let (w, h) = match (u16::try_from(width), u16::try_from(height)) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => (w, h),
        _ => return Err(enc_err("size not in 1..=65535".into())),
    };
    if width.checked_mul(height).and_then(|n| n.checked_mul(3)) != Some(rgb.len()) {
        return Err(enc_err(format!("{} RGB bytes", rgb.len())));
    }
    let mut out = Vec::with_capacity(rgb.len() / 4);
    let mut enc = jpeg_encoder::Encoder::new(&mut out, settings.quality);
    enc.set_sampling_factor(match settings.subsampling {
        Subsampling::S444 => jpeg_encoder::SamplingFactor::F_1_1,
        Subsampling::S420 => jpeg_encoder::SamplingFactor::F_2_2,
    });
    enc.set_chroma_subsampling_method(jpeg_encoder::ChromaSubsamplingMethod::Average);
    enc.encode(rgb, w, h, jpeg_encoder::ColorType::Rgb).map_err(|e| enc_err(e.to_string()))?;
    Ok(out)
}

/// Decoder options: RGB output, no image larger than `max_side` on either side (bounds the
/// decoder's allocations by what the caller expects, not by the stream's header).
fn options(max_side: usize) -> DecoderOptions {
    DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_strict_mode(false)
        .set_max_width(max_side)
        .set_max_height(max_side)
}

/// Decode `bytes`, which must be a `width x height` colour JPEG, into `out`
/// (`width * height * 3` bytes, row-major RGB). The header is checked before decoding.
pub fn decode_rgb_into(
    bytes: &[u8],
    width: usize,
    height: usize,
    out: &mut [u8],
) -> Result<(), JpegError> {
    let want = || format!("{width}x{height} RGB ({} bytes)", width * height * 3);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(
        ZCursor::new(bytes),
        options(width.max(height).max(1)),
    );
    dec.decode_headers().map_err(|e| JpegError::Decode(format!("{e:?}")))?;
    let (w, h) = dec.dimensions().ok_or_else(|| JpegError::Decode("no frame header".into()))?;
    let comps = dec.info().map_or(0, |i| i.components);
    if (w, h) != (width, height) || comps != 3 || out.len() != width * height * 3 {
        return Err(JpegError::Shape {
            got: format!("{w}x{h} with {comps} components into {} bytes", out.len()),
            want: want(),
        });
    }
    dec.decode_into(out).map_err(|e| JpegError::Decode(format!("{e:?}")))
}

/// Width and height from a JPEG header (no pixels decoded).
pub fn dimensions(bytes: &[u8]) -> Result<(usize, usize), JpegError> {
    let mut dec =
        zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options(usize::MAX));
    dec.decode_headers().map_err(|e| JpegError::Decode(format!("{e:?}")))?;
    dec.dimensions().ok_or_else(|| JpegError::Decode("no frame header".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth test image with fine detail in one corner.
    fn image(w: usize, h: usize) -> Vec<u8> {
        let mut v = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                let fine = if x < w / 4 && y < h / 4 { ((x ^ y) & 1) as u8 * 40 } else { 0 };
                v.push((x * 255 / w) as u8 / 2 + fine);
                v.push((y * 255 / h) as u8 / 2 + fine);
                v.push(((x + y) * 255 / (w + h)) as u8 / 2 + 60);
            }
        }
        v
    }

    fn psnr(a: &[u8], b: &[u8]) -> f64 {
        let mse =
            a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum::<f64>()
                / a.len() as f64;
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }

    #[test]
    fn roundtrip_both_subsamplings() {
        let (w, h) = (64, 48);
        let img = image(w, h);
        let mut sizes = Vec::new();
        for sub in [Subsampling::S444, Subsampling::S420] {
            let s = JpegSettings { quality: 95, subsampling: sub };
            let bytes = encode_rgb(&img, w, h, &s).unwrap();
            assert_eq!(dimensions(&bytes).unwrap(), (w, h));
            let mut out = vec![0u8; w * h * 3];
            decode_rgb_into(&bytes, w, h, &mut out).unwrap();
            let p = psnr(&img, &out);
            assert!(p > 30.0, "{sub}: PSNR {p}");
            sizes.push(bytes.len());
            // Deterministic bytes.
            assert_eq!(encode_rgb(&img, w, h, &s).unwrap(), bytes);
        }
        assert!(sizes[1] < sizes[0], "4:2:0 must be smaller than 4:4:4: {sizes:?}");
    }

    #[test]
    fn subsampling_is_in_the_stream() {
        // SOF0 component sampling bytes: 0x22 for luma under 4:2:0, 0x11 under 4:4:4.
        let img = image(32, 32);
        for (sub, luma) in [(Subsampling::S444, 0x11u8), (Subsampling::S420, 0x22)] {
            let b =
                encode_rgb(&img, 32, 32, &JpegSettings { quality: 90, subsampling: sub }).unwrap();
            let sof = b.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
            // FFC0, length(2), precision(1), height(2), width(2), ncomp(1), [id, hv, tq]...
            assert_eq!(b[sof + 9], 3);
            assert_eq!(b[sof + 11], luma, "{sub}");
            assert_eq!(b[sof + 14], 0x11);
        }
    }

    #[test]
    fn wrong_size_and_garbage_are_refused() {
        let img = image(32, 16);
        let b = encode_rgb(&img, 32, 16, &JpegSettings::default()).unwrap();
        let mut out = vec![0u8; 32 * 16 * 3];
        assert!(matches!(decode_rgb_into(&b, 16, 32, &mut out), Err(JpegError::Shape { .. })));
        let mut small = vec![0u8; 10];
        assert!(matches!(decode_rgb_into(&b, 32, 16, &mut small), Err(JpegError::Shape { .. })));
        assert!(decode_rgb_into(&b[..20], 32, 16, &mut out).is_err());
        assert!(decode_rgb_into(b"not a jpeg", 32, 16, &mut out).is_err());
        let bad_q = JpegSettings { quality: 0, subsampling: Subsampling::S420 };
        assert!(matches!(encode_rgb(&img, 32, 16, &bad_q), Err(JpegError::Settings(_))));
        assert!(encode_rgb(&img[..5], 32, 16, &JpegSettings::default()).is_err());
        assert_eq!("4:2:0".parse::<Subsampling>().unwrap(), Subsampling::S420);
        assert!("4:2:2".parse::<Subsampling>().is_err());
    }
}
