//! Inline SVG plots (no scripts, no network): histograms, cumulative curves and bar charts,
//! plus the base64 encoding used to embed images. Output is deterministic text.

use std::fmt::Write;

const W: f64 = 420.0;
const H: f64 = 220.0;
const L: f64 = 48.0;
const B: f64 = 36.0;
const PAL: [&str; 4] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn frame(title: &str, xlabel: &str, ylabel: &str, xmax_label: &str, ymax_label: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" \
         viewBox=\"0 0 {W} {H}\" font-family=\"sans-serif\" font-size=\"11\">\
         <rect width=\"{W}\" height=\"{H}\" fill=\"#fff\"/>\
         <text x=\"{}\" y=\"14\" text-anchor=\"middle\" font-weight=\"bold\">{}</text>\
         <line x1=\"{L}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#333\"/>\
         <line x1=\"{L}\" y1=\"22\" x2=\"{L}\" y2=\"{}\" stroke=\"#333\"/>\
         <text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\
         <text x=\"12\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 12 {})\">{}</text>\
         <text x=\"{L}\" y=\"{}\" text-anchor=\"middle\">0</text>\
         <text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\
         <text x=\"{}\" y=\"26\" text-anchor=\"end\">{}</text>",
        W / 2.0,
        esc(title),
        H - B,
        W - 10.0,
        H - B,
        H - B,
        (L + W - 10.0) / 2.0,
        H - 6.0,
        esc(xlabel),
        (H - B + 22.0) / 2.0,
        (H - B + 22.0) / 2.0,
        esc(ylabel),
        H - B + 13.0,
        W - 10.0,
        H - B + 13.0,
        esc(xmax_label),
        L - 3.0,
        esc(ymax_label),
    );
    s
}

fn px(x: f64, xmax: f64) -> f64 {
    L + (W - 10.0 - L) * (x / xmax).clamp(0.0, 1.0)
}

fn py(y: f64, ymax: f64) -> f64 {
    (H - B) - (H - B - 22.0) * (y / ymax).clamp(0.0, 1.0)
}

/// Histogram counts of `values` in `bins` equal bins over `[0, xmax]`; values above `xmax`
/// go to the last bin, NaN values are dropped.
pub fn histogram_counts(values: &[f64], bins: usize, xmax: f64) -> Vec<u64> {
    let mut c = vec![0u64; bins.max(1)];
    for &v in values.iter().filter(|v| v.is_finite()) {
        let i = ((v / xmax) * bins as f64).floor().max(0.0) as usize;
        let last = c.len() - 1;
        c[i.min(last)] += 1;
    }
    c
}

/// A histogram plot of pre-computed `counts` over `[0, xmax]`.
pub fn histogram(title: &str, xlabel: &str, counts: &[u64], xmax: f64) -> String {
    let ymax = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let mut s = frame(title, xlabel, "pairs", &fmt_num(xmax), &fmt_num(ymax));
    let n = counts.len().max(1) as f64;
    for (i, &c) in counts.iter().enumerate() {
        let x0 = px(i as f64 * xmax / n, xmax);
        let x1 = px((i + 1) as f64 * xmax / n, xmax);
        let y = py(c as f64, ymax);
        let _ = write!(
            s,
            "<rect x=\"{x0:.1}\" y=\"{y:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"/>",
            (x1 - x0 - 1.0).max(0.5),
            (H - B - y).max(0.0),
            PAL[0]
        );
    }
    s.push_str("</svg>");
    s
}

/// Cumulative fraction curves (one per named series) of errors over `[0, xmax]`; NaN and
/// infinite values count as failures (never reached).
pub fn cumulative(title: &str, xlabel: &str, series: &[(&str, &[f64])], xmax: f64) -> String {
    let mut s = frame(title, xlabel, "fraction of pairs", &fmt_num(xmax), "1");
    for (k, (name, vals)) in series.iter().enumerate() {
        let colour = PAL[k % PAL.len()];
        let total = vals.len().max(1) as f64;
        let mut v: Vec<f64> = vals.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let mut pts = format!("{:.1},{:.1}", px(0.0, xmax), py(0.0, 1.0));
        for (i, x) in v.iter().enumerate() {
            if *x > xmax {
                break;
            }
            let _ = write!(
                pts,
                " {:.1},{:.1} {:.1},{:.1}",
                px(*x, xmax),
                py(i as f64 / total, 1.0),
                px(*x, xmax),
                py((i + 1) as f64 / total, 1.0)
            );
        }
        let reached = v.iter().filter(|x| **x <= xmax).count() as f64 / total;
        let _ = write!(pts, " {:.1},{:.1}", px(xmax, xmax), py(reached, 1.0));
        let _ = write!(
            s,
            "<polyline points=\"{pts}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"/>\
             <text x=\"{}\" y=\"{}\" fill=\"{colour}\">{}</text>",
            L + 8.0,
            40.0 + 14.0 * k as f64,
            esc(name)
        );
    }
    s.push_str("</svg>");
    s
}

/// A bar chart of labelled counts.
pub fn bars(title: &str, xlabel: &str, items: &[(String, u64)]) -> String {
    let ymax = items.iter().map(|i| i.1).max().unwrap_or(0).max(1) as f64;
    let mut s = frame(title, xlabel, "pairs", "", &fmt_num(ymax));
    let n = items.len().max(1) as f64;
    let slot = (W - 10.0 - L) / n;
    for (i, (label, c)) in items.iter().enumerate() {
        let x = L + slot * i as f64;
        let y = py(*c as f64, ymax);
        let _ = write!(
            s,
            "<rect x=\"{:.1}\" y=\"{y:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"9\">{}</text>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"9\">{c}</text>",
            x + 2.0,
            (slot - 4.0).max(0.5),
            (H - B - y).max(0.0),
            PAL[2],
            x + slot / 2.0,
            H - B + 12.0,
            esc(label),
            x + slot / 2.0,
            (y - 3.0).max(30.0),
        );
    }
    s.push_str("</svg>");
    s
}

/// Short number formatting for axis labels.
pub fn fmt_num(x: f64) -> String {
    if x == x.round() && x.abs() < 1e6 {
        format!("{x:.0}")
    } else if x.abs() >= 0.01 {
        format!("{x:.2}")
    } else {
        format!("{x:.1e}")
    }
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for ch in data.chunks(3) {
        let b = [ch[0], *ch.get(1).unwrap_or(&0), *ch.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= ch.len() {
                out.push(char::from(T[((n >> (18 - 6 * k)) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (i, o) in
            [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foobar", "Zm9vYmFy")]
        {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn histogram_counts_clamp_and_drop_nan() {
        let c = histogram_counts(&[0.0, 0.5, 0.99, 1.0, 7.0, f64::NAN], 2, 1.0);
        assert_eq!(c, vec![1, 4]);
    }
}
