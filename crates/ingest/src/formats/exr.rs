//! Single-channel OpenEXR depth maps (half or float samples), as OpenCV writes them for
//! Habitat's `_depth.exr` (half), DUSt3R's processed `.exr` (float) and MegaDepth /
//! BlendedMVS outputs. Read with the pure-Rust `exr` crate. With several channels, the first
//! of `Y`, `Z`, `depth`, `R` is taken. Values are returned as f32, as stored.

use std::io::Cursor;
use std::path::Path;

use exr::prelude::traits::*;
use exr::prelude::{
    AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, MetaData,
    SmallVec,
};
use half::f16;

use crate::error::{guarded, ErrorKind, Format, FormatError, WithPath};
use crate::limits::{read_file, Limits};

/// A single-channel float image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ExrDepth {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Channel name used.
    pub channel: String,
    /// Whether the samples were half floats.
    pub half: bool,
    /// `width * height` values.
    pub data: Vec<f32>,
}

const PREFERRED: [&str; 4] = ["Y", "Z", "depth", "R"];

/// Decodes EXR bytes (panics inside the `exr` crate are reported as decode errors).
pub fn decode_exr_depth(bytes: &[u8], limits: &Limits) -> Result<ExrDepth, ErrorKind> {
    guarded("EXR", || decode_unguarded(bytes, limits))
}

fn decode_unguarded(bytes: &[u8], limits: &Limits) -> Result<ExrDepth, ErrorKind> {
    if bytes.len() < 4 || bytes[..4] != [0x76, 0x2f, 0x31, 0x01] {
        let found = String::from_utf8_lossy(&bytes[..bytes.len().min(4)]).into_owned();
        return Err(ErrorKind::BadMagic { expected: "EXR magic 76 2f 31 01", found });
    }
    // Check the declared size before decoding any pixel.
    let meta = MetaData::read_from_buffered(Cursor::new(bytes), false)
        .map_err(|e| ErrorKind::decode("EXR", e))?;
    let header =
        meta.headers.first().ok_or_else(|| ErrorKind::Invalid("EXR without layers".into()))?;
    let size = header.layer_size;
    let nch = header.channels.list.len() as u64;
    limits.array_bytes(&[size.0 as u64, size.1 as u64, nch.max(1)], 4)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| ErrorKind::decode("EXR", e))?;
    let layer = image.layer_data;
    let (width, height) = (layer.size.0, layer.size.1);
    let mut chans = layer.channel_data.list.into_vec();
    let pick = if chans.len() == 1 {
        Some(0)
    } else {
        PREFERRED.iter().find_map(|p| chans.iter().position(|c| c.name.to_string() == *p))
    };
    let Some(i) = pick else {
        let names: Vec<String> = chans.iter().map(|c| c.name.to_string()).collect();
        return Err(ErrorKind::Unsupported(format!("no depth channel among {names:?}")));
    };
    let ch = chans.swap_remove(i);
    let (half, data) = match ch.sample_data {
        FlatSamples::F16(v) => {
            // F16C-vectorised where the CPU has it; the same values as `f16::to_f32`. Through a
            // small buffer, so that the output is written once (no zero-filling first).
            let mut out = Vec::with_capacity(v.len());
            let mut buf = [0f32; 1024];
            for c in v.chunks(buf.len()) {
                let b = &mut buf[..c.len()];
                half::slice::HalfFloatSliceExt::convert_to_f32_slice(c, b);
                out.extend_from_slice(b);
            }
            (true, out)
        }
        FlatSamples::F32(v) => (false, v),
        FlatSamples::U32(_) => return Err(ErrorKind::Unsupported("u32 EXR channel".into())),
    };
    if data.len() != width * height {
        return Err(ErrorKind::Invalid(format!("{} samples for {width}x{height}", data.len())));
    }
    Ok(ExrDepth { width, height, channel: ch.name.to_string(), half, data })
}

/// Reads a single-channel EXR file.
pub fn read_exr_depth(path: &Path, limits: &Limits) -> Result<ExrDepth, FormatError> {
    let bytes = read_file(path, Format::Exr, limits)?;
    decode_exr_depth(&bytes, limits).with_path(path, Format::Exr)
}

/// Encodes a single-channel EXR named `Y` (as OpenCV writes grayscale), half or float.
pub fn encode_exr_depth(
    width: usize,
    height: usize,
    data: &[f32],
    half: bool,
) -> Result<Vec<u8>, ErrorKind> {
    if data.len() != width * height {
        return Err(ErrorKind::Invalid(format!("{} samples for {width}x{height}", data.len())));
    }
    let samples = if half {
        FlatSamples::F16(data.iter().map(|&v| f16::from_f32(v)).collect())
    } else {
        FlatSamples::F32(data.to_vec())
    };
    let channels = AnyChannels::sort(SmallVec::from_vec(vec![AnyChannel::new("Y", samples)]));
    let layer =
        Layer::new((width, height), LayerAttributes::default(), Encoding::FAST_LOSSLESS, channels);
    let mut out = Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_buffered(&mut out)
        .map_err(|e| ErrorKind::decode("EXR", e))?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth(w: usize, h: usize) -> Vec<f32> {
        (0..w * h).map(|i| if i % 5 == 0 { 0.0 } else { 0.25 * i as f32 }).collect()
    }

    #[test]
    fn half_and_float_round_trip() {
        let l = Limits::default();
        let d = depth(17, 9);
        let f = decode_exr_depth(&encode_exr_depth(17, 9, &d, false).unwrap(), &l).unwrap();
        assert_eq!((f.width, f.height, f.half, f.channel.as_str()), (17, 9, false, "Y"));
        assert_eq!(f.data, d);
        let h = decode_exr_depth(&encode_exr_depth(17, 9, &d, true).unwrap(), &l).unwrap();
        assert!(h.half);
        for (a, b) in h.data.iter().zip(&d) {
            assert!((a - b).abs() <= b * 1e-3, "{a} vs {b}");
        }
    }

    #[test]
    fn half_samples_convert_exactly_across_chunks() {
        // 2100 samples: the f16 -> f32 conversion runs in several 1024-sample pieces.
        let (w, h) = (300, 7);
        let d: Vec<f32> = (0..w * h).map(|i| (i as f32 * 0.37).sin() * 60.0 + 61.0).collect();
        let e = decode_exr_depth(&encode_exr_depth(w, h, &d, true).unwrap(), &Limits::default());
        let want: Vec<f32> = d.iter().map(|&v| f16::from_f32(v).to_f32()).collect();
        assert_eq!(e.unwrap().data, want);
    }

    #[test]
    fn bad_exr() {
        let l = Limits::default();
        assert!(matches!(decode_exr_depth(b"\x89PNG", &l), Err(ErrorKind::BadMagic { .. })));
        let b = encode_exr_depth(64, 64, &depth(64, 64), false).unwrap();
        for cut in [4, 50, b.len() / 2, b.len() - 1] {
            assert!(decode_exr_depth(&b[..cut], &l).is_err(), "cut {cut}");
        }
        let tiny = Limits { max_array_bytes: 1000, ..l };
        assert!(matches!(decode_exr_depth(&b, &tiny), Err(ErrorKind::TooLarge { .. })));
        assert!(encode_exr_depth(2, 2, &[0.0; 3], true).is_err());
    }
}
