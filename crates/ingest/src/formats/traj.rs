//! ARKitScenes `lowres_wide.traj`: one line per pose, `timestamp rx ry rz tx ty tz` with an
//! axis-angle rotation (radians) and a translation (metres). As stored, the transform is
//! world-to-camera (Apple's `TrajStringToMatrix` names it `w_to_p` and inverts it); no
//! conversion happens here.

use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::text::{data_lines, finite, numbers};
use crate::limits::{read_text, Limits};

/// One trajectory line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajEntry {
    /// Timestamp (seconds, as in the file).
    pub timestamp: f64,
    /// Axis-angle rotation (radians).
    pub axis_angle: [f64; 3],
    /// Translation (metres).
    pub translation: [f64; 3],
}

/// Parses a `.traj`; entries keep file order, timestamps must strictly increase.
pub fn parse_traj(text: &str, limits: &Limits) -> Result<Vec<TrajEntry>, ErrorKind> {
    let lines = data_lines(text, limits)?;
    let mut out: Vec<TrajEntry> = Vec::with_capacity(lines.len());
    for (ln, l) in lines {
        let v = numbers(l, ln)?;
        finite(&v, ln)?;
        let [timestamp, rx, ry, rz, tx, ty, tz] = v[..] else {
            return Err(ErrorKind::line(
                ln,
                format!("{} values, expected 7 (ts rx ry rz tx ty tz)", v.len()),
            ));
        };
        if let Some(prev) = out.last() {
            if timestamp <= prev.timestamp {
                return Err(ErrorKind::line(
                    ln,
                    format!(
                        "timestamp {timestamp} does not increase (previous {})",
                        prev.timestamp
                    ),
                ));
            }
        }
        out.push(TrajEntry { timestamp, axis_angle: [rx, ry, rz], translation: [tx, ty, tz] });
    }
    Ok(out)
}

/// Reads a `.traj` file.
pub fn read_traj(path: &Path, limits: &Limits) -> Result<Vec<TrajEntry>, FormatError> {
    parse_traj(&read_text(path, Format::Traj, limits)?, limits).with_path(path, Format::Traj)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn good_and_bad() {
        let l = Limits::default();
        let t = parse_traj("305.244 0.1 -0.2 0.3 1 2 3\n\n305.261 0 0 0 -1 -2 -3\n", &l).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].axis_angle, [0.1, -0.2, 0.3]);
        assert_eq!(t[1].translation, [-1.0, -2.0, -3.0]);
        assert!(parse_traj("1 0 0 0 1 2\n", &l).unwrap_err().to_string().contains("line 1"));
        assert!(parse_traj("2 0 0 0 1 2 3\n1 0 0 0 1 2 3\n", &l).is_err());
        assert!(parse_traj("1 0 0 nan 1 2 3\n", &l).is_err());
        let tiny = Limits { max_items: 1, ..l };
        assert!(matches!(
            parse_traj("1 0 0 0 1 2 3\n2 0 0 0 1 2 3\n", &tiny),
            Err(ErrorKind::TooLarge { .. })
        ));
    }
}
