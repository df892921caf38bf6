//! MVSNet / BlendedMVS camera files (`cams/{id:08}_cam.txt`):
//!
//! ```text
//! extrinsic
//! e00 e01 e02 e03        (4 rows: world-to-camera [R|t; 0 0 0 1])
//! ...
//!
//! intrinsic
//! k00 k01 k02            (3 rows, pixels)
//! ...
//!
//! DEPTH_MIN DEPTH_INTERVAL [DEPTH_NUM DEPTH_MAX]
//! ```
//!
//! Numbers are returned as stored; the depth-range values may be <= 0 for some cameras (the
//! BlendedMVS README says so) and are not validated here.

use std::path::Path;

use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::text::{finite, numbers};
use crate::limits::{read_text, Limits};

/// One parsed `cam.txt`.
#[derive(Debug, Clone, PartialEq)]
pub struct CamTxt {
    /// World-to-camera 4x4, row-major, as stored.
    pub extrinsic: [[f64; 4]; 4],
    /// 3x3 intrinsics, row-major, as stored.
    pub intrinsic: [[f64; 3]; 3],
    /// The depth line's values (1 to 4 of them: min, interval, num, max); empty if absent.
    pub depth_range: Vec<f64>,
}

/// Parses a `cam.txt`.
pub fn parse_cam_txt(text: &str) -> Result<CamTxt, ErrorKind> {
    let lines: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty())
        .take(64)
        .collect();
    let find = |kw: &str| {
        lines
            .iter()
            .position(|(_, l)| l.eq_ignore_ascii_case(kw))
            .ok_or_else(|| ErrorKind::Invalid(format!("no {kw:?} line")))
    };
    let (e, k) = (find("extrinsic")?, find("intrinsic")?);
    if k < e + 5 {
        return Err(ErrorKind::Invalid("'intrinsic' must follow the 4 extrinsic rows".into()));
    }
    let mut extrinsic = [[0.0; 4]; 4];
    for (r, row) in extrinsic.iter_mut().enumerate() {
        let (ln, l) = lines[e + 1 + r];
        let v = numbers(l, ln)?;
        finite(&v, ln)?;
        *row = v.try_into().map_err(|v: Vec<f64>| {
            ErrorKind::line(ln, format!("extrinsic row has {} values, expected 4", v.len()))
        })?;
    }
    let mut intrinsic = [[0.0; 3]; 3];
    for (r, row) in intrinsic.iter_mut().enumerate() {
        let &(ln, l) = lines
            .get(k + 1 + r)
            .ok_or_else(|| ErrorKind::Invalid("fewer than 3 intrinsic rows".into()))?;
        let v = numbers(l, ln)?;
        finite(&v, ln)?;
        *row = v.try_into().map_err(|v: Vec<f64>| {
            ErrorKind::line(ln, format!("intrinsic row has {} values, expected 3", v.len()))
        })?;
    }
    let depth_range = match lines.get(k + 4) {
        Some(&(ln, l)) => {
            let v = numbers(l, ln)?;
            if v.len() > 4 {
                return Err(ErrorKind::line(
                    ln,
                    format!("depth line has {} values, expected 1 to 4", v.len()),
                ));
            }
            v
        }
        None => Vec::new(),
    };
    Ok(CamTxt { extrinsic, intrinsic, depth_range })
}

/// Reads a `cam.txt` file.
pub fn read_cam_txt(path: &Path, limits: &Limits) -> Result<CamTxt, FormatError> {
    let small = Limits { max_file_bytes: limits.max_file_bytes.min(1 << 16), ..*limits };
    parse_cam_txt(&read_text(path, Format::CamTxt, &small)?).with_path(path, Format::CamTxt)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "extrinsic\n0.9 0.1 0 1.5\n-0.1 0.9 0 2\n0 0 1 -3\n0 0 0 1\n\nintrinsic\n1000 0 384\n0 1001 288\n0 0 1\n\n-0.5 0.01 192 2.4\n";

    #[test]
    fn parses_mvsnet_camera() {
        let c = parse_cam_txt(GOOD).unwrap();
        assert_eq!(c.extrinsic[0], [0.9, 0.1, 0.0, 1.5]);
        assert_eq!(c.extrinsic[2][3], -3.0);
        assert_eq!(c.intrinsic[1], [0.0, 1001.0, 288.0]);
        assert_eq!(c.depth_range, vec![-0.5, 0.01, 192.0, 2.4]);
        let two = GOOD.replace("-0.5 0.01 192 2.4", "425.0 2.5");
        assert_eq!(parse_cam_txt(&two).unwrap().depth_range, vec![425.0, 2.5]);
    }

    #[test]
    fn rejects_bad_cameras() {
        assert!(parse_cam_txt("").is_err());
        assert!(parse_cam_txt(&GOOD.replace("0 1001 288", "0 1001")).is_err());
        assert!(parse_cam_txt(&GOOD.replace("0.9 0.1 0 1.5", "0.9 x 0 1.5"))
            .unwrap_err()
            .to_string()
            .contains("line 2"));
        assert!(parse_cam_txt(&GOOD.replace("-3", "nan")).is_err());
        assert!(parse_cam_txt(&GOOD.replace("intrinsic\n", "")).is_err());
        assert!(parse_cam_txt(&GOOD.replace("-0.5 0.01 192 2.4", "1 2 3 4 5")).is_err());
    }
}
