//! LMB Freiburg `.float3` arrays (StaticThings3D `depths`, `poses`, `intrinsics`), as read by
//! robustmvd's / DUSt3R's `readFloat`: the ASCII line `float`, a line with `ndim`, `ndim` lines
//! with the dimensions stored in **reversed** order (width before height), then raw
//! little-endian f32.
//!
//! The returned shape is the logical numpy shape `readFloat` produces: 1D `[n]`,
//! 2D `[rows, cols]` (the stored dims reversed; e.g. a depth map `[H, W]`, a pose `[4, 4]`),
//! 3D `[H, W, C]`: 3D data is stored planar (C planes of H x W) and is interleaved here.

use std::path::Path;

use super::pfm::{stream_samples, Samples};
use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::limits::{read_file, Limits};

/// A decoded `.float3` array.
#[derive(Debug, Clone, PartialEq)]
pub struct Float3 {
    /// Logical shape (see the module docs).
    pub shape: Vec<usize>,
    /// Values in C order of `shape`.
    pub data: Vec<f32>,
}

fn line<'a>(buf: &'a [u8], pos: &mut usize, what: &'static str) -> Result<&'a str, ErrorKind> {
    let rest = buf.get(*pos..).unwrap_or(&[]);
    let n = rest.iter().take(64).position(|&c| c == b'\n').ok_or(ErrorKind::Truncated {
        what,
        offset: *pos as u64,
        needed: 1,
        available: rest.len().min(64) as u64,
    })?;
    let s = std::str::from_utf8(&rest[..n])
        .map_err(|_| ErrorKind::Invalid(format!("{what} is not text")))?;
    *pos += n + 1;
    Ok(s.trim_end_matches('\r'))
}

/// Parses the text header: the stored dimensions and where the data starts (the byte size
/// is checked against the limits).
fn parse_header(buf: &[u8], limits: &Limits) -> Result<(Vec<u64>, usize, usize), ErrorKind> {
    let mut pos = 0;
    let magic = line(buf, &mut pos, "float3 magic").map_err(|_| ErrorKind::BadMagic {
        expected: "float\\n",
        found: String::from_utf8_lossy(&buf[..buf.len().min(8)]).into_owned(),
    })?;
    if magic != "float" {
        return Err(ErrorKind::BadMagic {
            expected: "float\\n",
            found: magic.chars().take(8).collect(),
        });
    }
    let nd = line(buf, &mut pos, "float3 ndim")?;
    let ndim: usize =
        nd.trim().parse().map_err(|_| ErrorKind::Invalid(format!("bad ndim {nd:?}")))?;
    if !(1..=3).contains(&ndim) {
        return Err(ErrorKind::Unsupported(format!("float3 with {ndim} dimensions")));
    }
    let mut stored = Vec::with_capacity(ndim);
    for _ in 0..ndim {
        let d = line(buf, &mut pos, "float3 dimension")?;
        stored.push(
            d.trim()
                .parse::<u64>()
                .map_err(|_| ErrorKind::Invalid(format!("bad dimension {d:?}")))?,
        );
    }
    let nbytes = limits.array_bytes(&stored, 4)? as usize;
    Ok((stored, pos, nbytes))
}

/// Appends little-endian f32 samples to `out`.
fn push_le(out: &mut Vec<f32>, raw: &[u8]) {
    out.extend(raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])));
}

/// Parses `.float3` bytes.
pub fn parse_float3(buf: &[u8], limits: &Limits) -> Result<Float3, ErrorKind> {
    let (stored, pos, nbytes) = parse_header(buf, limits)?;
    let raw = buf.get(pos..pos + nbytes).ok_or(ErrorKind::Truncated {
        what: "float3 data",
        offset: pos as u64,
        needed: nbytes as u64,
        available: buf.len().saturating_sub(pos) as u64,
    })?;
    if buf.len() > pos + nbytes {
        return Err(ErrorKind::Invalid(format!(
            "{} trailing bytes after the data",
            buf.len() - pos - nbytes
        )));
    }
    let mut vals = Vec::with_capacity(nbytes / 4);
    push_le(&mut vals, raw);
    let rev: Vec<usize> = stored.iter().rev().map(|&d| d as usize).collect();
    match rev[..] {
        [c, h, w] => {
            // numpy: reshape (C, H, W) then transpose to (H, W, C).
            let mut data = vec![0f32; vals.len()];
            for ci in 0..c {
                for y in 0..h {
                    for x in 0..w {
                        data[(y * w + x) * c + ci] = vals[(ci * h + y) * w + x];
                    }
                }
            }
            Ok(Float3 { shape: vec![h, w, c], data })
        }
        _ => Ok(Float3 { shape: rev, data: vals }),
    }
}

/// Reads a `.float3` file.
///
/// 1D and 2D arrays (depth maps, poses, intrinsics) are decoded from the file in chunks
/// straight into the output (`stream_samples`); 3D arrays and anything unusual (an error, a
/// long header) read the whole file and go through [`parse_float3`], which gives the same
/// result.
pub fn read_float3(path: &Path, limits: &Limits) -> Result<Float3, FormatError> {
    let header = |head: &[u8]| {
        let (stored, start, len) = parse_header(head, limits).ok()?;
        (stored.len() <= 2).then_some((stored, Samples { start, len, unit: 4 }))
    };
    let init = |stored: &Vec<u64>| Vec::with_capacity(stored.iter().product::<u64>() as usize);
    let put = |out: &mut Vec<f32>, _: usize, raw: &[u8]| push_le(out, raw);
    if let Some((stored, data)) = stream_samples(path, limits, header, init, put) {
        let shape = stored.iter().rev().map(|&d| d as usize).collect();
        return Ok(Float3 { shape, data });
    }
    let buf = read_file(path, Format::Float3, limits)?;
    parse_float3(&buf, limits).with_path(path, Format::Float3)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(stored_dims: &[usize], vals: &[f32]) -> Vec<u8> {
        let mut b = format!("float\n{}\n", stored_dims.len()).into_bytes();
        for d in stored_dims {
            b.extend(format!("{d}\n").bytes());
        }
        for v in vals {
            b.extend(v.to_le_bytes());
        }
        b
    }

    #[test]
    fn two_d_reversed_dims() {
        // Stored dims "3, 2" (width 3, height 2) -> shape [2, 3], row-major.
        let v: Vec<f32> = (0..6).map(|i| i as f32).collect();
        let a = parse_float3(&file(&[3, 2], &v), &Limits::default()).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, v);
        let k = parse_float3(
            &file(&[3, 3], &[500.0, 0.0, 480.0, 0.0, 500.0, 270.0, 0.0, 0.0, 1.0]),
            &Limits::default(),
        )
        .unwrap();
        assert_eq!(k.data[2], 480.0);
    }

    #[test]
    fn three_d_planar_to_interleaved() {
        // Stored dims (W=2, H=1, C=3): planes [0,1], [10,11], [20,21].
        let a = parse_float3(
            &file(&[2, 1, 3], &[0.0, 1.0, 10.0, 11.0, 20.0, 21.0]),
            &Limits::default(),
        )
        .unwrap();
        assert_eq!(a.shape, vec![1, 2, 3]);
        assert_eq!(a.data, vec![0.0, 10.0, 20.0, 1.0, 11.0, 21.0]);
    }

    #[test]
    fn hostile() {
        let l = Limits::default();
        assert!(matches!(parse_float3(b"PIEH....", &l), Err(ErrorKind::BadMagic { .. })));
        assert!(matches!(parse_float3(b"float\n2\n3\n", &l), Err(ErrorKind::Truncated { .. })));
        assert!(matches!(
            parse_float3(&file(&[3, 2], &[0.0; 5]), &l),
            Err(ErrorKind::Truncated { .. })
        ));
        assert!(matches!(parse_float3(&file(&[3, 2], &[0.0; 7]), &l), Err(ErrorKind::Invalid(_))));
        assert!(matches!(
            parse_float3(b"float\n2\n999999999\n999999999\n", &l),
            Err(ErrorKind::TooLarge { .. })
        ));
        assert!(matches!(parse_float3(b"float\n7\n", &l), Err(ErrorKind::Unsupported(_))));
        assert!(parse_float3(b"float\n2\n-3\n2\n", &l).is_err());
    }

    #[test]
    fn streamed_file_reads_match_the_byte_parser() {
        let dir = tempfile::tempdir().unwrap();
        let l = Limits::default();
        // A depth map of several chunks, a 4x4 pose (all in the first bytes), 1D, and 3D
        // (whole-file path).
        for dims in [vec![960, 54], vec![4, 4], vec![7], vec![5, 4, 3]] {
            let n: usize = dims.iter().product();
            let vals: Vec<f32> = (0..n).map(|i| (i as f32).cos() * 50.0).collect();
            let b = file(&dims, &vals);
            let p = dir.path().join("x.float3");
            std::fs::write(&p, &b).unwrap();
            assert_eq!(read_float3(&p, &l).unwrap(), parse_float3(&b, &l).unwrap());
            for bad in [&b[..b.len() - 1], &[b.as_slice(), &[0u8]].concat()[..]] {
                std::fs::write(&p, bad).unwrap();
                let e = read_float3(&p, &l).unwrap_err();
                let want = parse_float3(bad, &l).unwrap_err();
                assert!(e.to_string().contains(&want.to_string()), "{e} / {want}");
            }
        }
    }
}
