//! Helpers for the whitespace-separated numeric text formats (crate-internal).

use crate::error::ErrorKind;
use crate::limits::Limits;

/// Parses every whitespace-separated token of `line` as f64, naming the 1-based line.
pub(crate) fn numbers(line: &str, ln: usize) -> Result<Vec<f64>, ErrorKind> {
    line.split_ascii_whitespace()
        .map(|t| t.parse::<f64>().map_err(|_| ErrorKind::line(ln, format!("not a number: {t:?}"))))
        .collect()
}

/// Non-empty lines with 1-based numbers, refusing more than `limits.max_items` lines.
pub(crate) fn data_lines<'a>(
    text: &'a str,
    limits: &Limits,
) -> Result<Vec<(usize, &'a str)>, ErrorKind> {
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if !l.is_empty() {
            out.push((i + 1, l));
            limits.check_items("number of lines", out.len() as u64)?;
        }
    }
    Ok(out)
}

/// Requires every value to be finite.
pub(crate) fn finite(v: &[f64], ln: usize) -> Result<(), ErrorKind> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(ErrorKind::line(ln, format!("value {} is not finite ({})", i + 1, v[i]))),
        None => Ok(()),
    }
}
