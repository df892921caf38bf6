//! RealEstate10K camera files (`<clip_id>.txt`): line 1 is the YouTube URL, then one line per
//! frame with 19 numbers: `timestamp_us fx fy cx cy k1 k2` followed by a row-major 3x4
//! world-to-camera `[R|t]` (OpenCV axes). Intrinsics are normalised by the frame width /
//! height; de-normalising for a given frame size is [`Re10kFrame::pixel_intrinsics`].

use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::text::{data_lines, finite, numbers};
use crate::limits::{read_text, Limits};

/// One frame line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Re10kFrame {
    /// Timestamp in microseconds.
    pub timestamp_us: u64,
    /// `fx / width`.
    pub fx: f64,
    /// `fy / height`.
    pub fy: f64,
    /// `cx / width`.
    pub cx: f64,
    /// `cy / height`.
    pub cy: f64,
    /// Radial distortion as stored (zero in the release).
    pub k: [f64; 2],
    /// World-to-camera `[R|t]`, row-major 3x4.
    pub cam_from_world: [[f64; 4]; 3],
}

impl Re10kFrame {
    /// `(fx, fy, cx, cy)` in pixels for a `width x height` frame (plain multiplication; the
    /// pixel-origin convention is the adapter's decision).
    pub fn pixel_intrinsics(&self, width: u32, height: u32) -> [f64; 4] {
        let (w, h) = (f64::from(width), f64::from(height));
        [self.fx * w, self.fy * h, self.cx * w, self.cy * h]
    }
}

/// A parsed camera file.
#[derive(Debug, Clone, PartialEq)]
pub struct Re10kCameras {
    /// The YouTube URL of line 1.
    pub url: String,
    /// Frames in file order.
    pub frames: Vec<Re10kFrame>,
}

/// Parses a camera file.
pub fn parse_re10k(text: &str, limits: &Limits) -> Result<Re10kCameras, ErrorKind> {
    let lines = data_lines(text, limits)?;
    let mut it = lines.into_iter();
    let (ln, url) = it.next().ok_or_else(|| ErrorKind::Invalid("empty camera file".into()))?;
    if !(url.starts_with("http://") || url.starts_with("https://"))
        || url.contains(char::is_whitespace)
    {
        return Err(ErrorKind::line(
            ln,
            format!("expected a URL, found {:?}", url.chars().take(60).collect::<String>()),
        ));
    }
    let mut frames = Vec::new();
    for (ln, l) in it {
        let mut toks = l.split_ascii_whitespace();
        let ts = toks.next().unwrap_or("");
        let timestamp_us: u64 = ts
            .parse()
            .map_err(|_| ErrorKind::line(ln, format!("timestamp {ts:?} is not an integer")))?;
        let v = numbers(&toks.collect::<Vec<_>>().join(" "), ln)?;
        finite(&v, ln)?;
        if v.len() != 18 {
            return Err(ErrorKind::line(
                ln,
                format!("{} values after the timestamp, expected 18", v.len()),
            ));
        }
        let mut cam_from_world = [[0.0; 4]; 3];
        for (i, x) in v[6..].iter().enumerate() {
            cam_from_world[i / 4][i % 4] = *x;
        }
        frames.push(Re10kFrame {
            timestamp_us,
            fx: v[0],
            fy: v[1],
            cx: v[2],
            cy: v[3],
            k: [v[4], v[5]],
            cam_from_world,
        });
    }
    Ok(Re10kCameras { url: url.to_owned(), frames })
}

/// Reads a camera file.
pub fn read_re10k(path: &Path, limits: &Limits) -> Result<Re10kCameras, FormatError> {
    parse_re10k(&read_text(path, Format::Re10k, limits)?, limits).with_path(path, Format::Re10k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_files() {
        let l = Limits::default();
        assert!(parse_re10k("", &l).is_err());
        assert!(parse_re10k("not a url\n", &l).unwrap_err().to_string().contains("line 1"));
        let head = "https://www.youtube.com/watch?v=x\n";
        assert_eq!(parse_re10k(head, &l).unwrap().frames.len(), 0);
        let row = "1 0.5 0.9 0.5 0.5 0 0 1 0 0 0 0 1 0 0 0 0 1 0";
        assert_eq!(
            parse_re10k(&format!("{head}{row}\n"), &l).unwrap().frames[0].cam_from_world[2],
            [0.0, 0.0, 1.0, 0.0]
        );
        assert!(parse_re10k(&format!("{head}{row} 5\n"), &l)
            .unwrap_err()
            .to_string()
            .contains("line 2"));
        assert!(parse_re10k(&format!("{head}1.5{}\n", &row[1..]), &l).is_err());
        assert!(parse_re10k(&format!("{head}{}\n", row.replace("0.9", "nan")), &l).is_err());
    }
}
