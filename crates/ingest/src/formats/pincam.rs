//! ARKitScenes `.pincam` intrinsics: one line `width height fx fy cx cy` (pixels).

use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::text::{finite, numbers};
use crate::limits::{read_text, Limits};

/// Parsed `.pincam`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pincam {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Focal length x (pixels).
    pub fx: f64,
    /// Focal length y (pixels).
    pub fy: f64,
    /// Principal point x (pixels, as stored).
    pub cx: f64,
    /// Principal point y (pixels, as stored).
    pub cy: f64,
}

/// Parses the text of a `.pincam`.
pub fn parse_pincam(text: &str, limits: &Limits) -> Result<Pincam, ErrorKind> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (i, l) = lines.next().ok_or_else(|| ErrorKind::Invalid("empty pincam".into()))?;
    if let Some((j, _)) = lines.next() {
        return Err(ErrorKind::line(j + 1, "pincam has more than one line"));
    }
    let v = numbers(l, i + 1)?;
    finite(&v, i + 1)?;
    let [w, h, fx, fy, cx, cy] = v[..] else {
        return Err(ErrorKind::line(
            i + 1,
            format!("{} values, expected 6 (w h fx fy cx cy)", v.len()),
        ));
    };
    let dim = |x: f64, what: &'static str| -> Result<u32, ErrorKind> {
        if x < 1.0 || x.fract() != 0.0 {
            return Err(ErrorKind::line(i + 1, format!("{what} {x} is not a positive integer")));
        }
        limits.check_dim(what, x as u64)?;
        Ok(x as u32)
    };
    if fx <= 0.0 || fy <= 0.0 {
        return Err(ErrorKind::line(i + 1, format!("non-positive focal length ({fx}, {fy})")));
    }
    Ok(Pincam { width: dim(w, "width")?, height: dim(h, "height")?, fx, fy, cx, cy })
}

/// Reads a `.pincam` file.
pub fn read_pincam(path: &Path, limits: &Limits) -> Result<Pincam, FormatError> {
    let small = Limits { max_file_bytes: limits.max_file_bytes.min(4096), ..*limits };
    parse_pincam(&read_text(path, Format::Pincam, &small)?, limits).with_path(path, Format::Pincam)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn good_and_bad() {
        let l = Limits::default();
        let p = parse_pincam("256 192 211.5 211.6 127.25 95.75\n", &l).unwrap();
        assert_eq!((p.width, p.height, p.fx, p.cy), (256, 192, 211.5, 95.75));
        assert_eq!(parse_pincam("256.0 192.0 1 1 0 0", &l).unwrap().width, 256);
        for bad in [
            "",
            "256 192 211 211 127",
            "256.5 192 1 1 0 0",
            "256 192 0 1 0 0",
            "256 192 1 1 0 x",
            "1 1 1 1 1 1\n2 2 2 2 2 2",
            "99999999 1 1 1 0 0",
            "256 192 inf 1 0 0",
        ] {
            assert!(parse_pincam(bad, &l).is_err(), "{bad:?}");
        }
    }
}
