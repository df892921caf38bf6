//! Resampling filters for RGB (separable, PIL-style support scaling when downsampling).
//!
//! Kernels are PIL's (`Resample.c`): bilinear = triangle (support 1), bicubic with a = -0.5
//! (support 2), Lanczos-3 = sinc(x) sinc(x/3) (support 3). When the scale s < 1 the kernel is
//! stretched by 1/s (antialiasing), as PIL does. DUSt3R resizes with PIL Lanczos when s < 1
//! and bicubic otherwise ([`Filter::dust3r`]). Unlike PIL, the sample positions follow
//! exactly the pixel mapping of the new K (see [`crate::resolution::Rescale::to_input`]) and
//! arithmetic is floating point, so results are close to, not bit-identical with, PIL's.

/// An RGB resampling filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filter {
    /// Triangle kernel (PIL `BILINEAR`).
    Bilinear,
    /// Cubic convolution, a = -0.5 (PIL `BICUBIC`).
    Bicubic,
    /// Lanczos with 3 lobes (PIL `LANCZOS`).
    Lanczos3,
}

impl Filter {
    /// DUSt3R's choice: Lanczos when downscaling (s < 1), bicubic otherwise.
    pub fn dust3r(scale: f64) -> Self {
        if scale < 1.0 {
            Filter::Lanczos3
        } else {
            Filter::Bicubic
        }
    }

    /// Kernel half-width in source pixels at scale 1.
    pub fn support(self) -> f64 {
        match self {
            Filter::Bilinear => 1.0,
            Filter::Bicubic => 2.0,
            Filter::Lanczos3 => 3.0,
        }
    }

    /// The kernel value at distance `x` (source pixels at scale 1).
    pub fn kernel(self, x: f64) -> f64 {
        let x = x.abs();
        match self {
            Filter::Bilinear => (1.0 - x).max(0.0),
            Filter::Bicubic => {
                let a = -0.5;
                if x < 1.0 {
                    ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0
                } else if x < 2.0 {
                    (((x - 5.0) * x + 8.0) * x - 4.0) * a
                } else {
                    0.0
                }
            }
            Filter::Lanczos3 => {
                if x < 3.0 {
                    sinc(x) * sinc(x / 3.0)
                } else {
                    0.0
                }
            }
        }
    }
}

fn sinc(x: f64) -> f64 {
    if x == 0.0 {
        1.0
    } else {
        let p = std::f64::consts::PI * x;
        p.sin() / p
    }
}

/// Taps of one output sample: first source index and normalised weights.
pub(crate) type Taps = (usize, Vec<f32>);

/// Taps for `out_len` outputs over a source of `src_len` samples. Output sample i has its
/// centre at source pixel-centre coordinate `(i + 0.5 + offset) / scale - 0.5`; source taps
/// outside [0, src_len) are dropped and the rest renormalised (PIL's edge handling).
pub(crate) fn taps(
    filter: Filter,
    out_len: usize,
    src_len: usize,
    scale: f64,
    offset: f64,
) -> Vec<Taps> {
    let stretch = (1.0 / scale).max(1.0);
    let support = filter.support() * stretch;
    let last = src_len.saturating_sub(1) as f64;
    (0..out_len)
        .map(|i| {
            // Centre in source edge coordinates (pixel x covers [x, x + 1)).
            let centre = (i as f64 + 0.5 + offset) / scale;
            let lo = (centre - support + 0.5).floor().max(0.0);
            let hi = (centre + support + 0.5).floor().min(src_len as f64);
            let (lo, hi) = (lo as usize, hi.max(0.0) as usize);
            let w: Vec<f64> = (lo..hi.max(lo))
                .map(|x| filter.kernel((x as f64 + 0.5 - centre) / stretch))
                .collect();
            let sum: f64 = w.iter().sum();
            if w.is_empty() || sum.abs() < 1e-12 {
                // Degenerate window (centre outside the source): nearest pixel.
                ((centre - 0.5).round().clamp(0.0, last) as usize, vec![1.0])
            } else {
                (lo, w.iter().map(|v| (v / sum) as f32).collect())
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_pil_values() {
        // Bicubic a = -0.5 at 0, 0.5, 1, 1.5: 1, 0.5625, 0, -0.0625 (hand evaluated).
        let b = Filter::Bicubic;
        assert_eq!([b.kernel(0.0), b.kernel(0.5), b.kernel(1.0)], [1.0, 0.5625, 0.0]);
        assert!((b.kernel(1.5) + 0.0625).abs() < 1e-15);
        assert_eq!(Filter::Bilinear.kernel(0.25), 0.75);
        assert_eq!(Filter::Lanczos3.kernel(0.0), 1.0);
        assert!(Filter::Lanczos3.kernel(1.0).abs() < 1e-15 && Filter::Lanczos3.kernel(3.0) == 0.0);
        assert_eq!(Filter::dust3r(0.7), Filter::Lanczos3);
        assert_eq!(Filter::dust3r(1.0 + 1e-8), Filter::Bicubic);
    }

    #[test]
    fn halving_bilinear_taps() {
        // Scale 0.5, bilinear stretched to support 2: output 0 centred at source edge 1.0,
        // taps at source centres 0.5, 1.5, 2.5 (distance 0.5, 0.5, 1.5 -> /2 -> 0.75, 0.75,
        // 0.25); source index -1 is dropped, so weights 0.75, 0.75, 0.25 renormalise.
        let t = taps(Filter::Bilinear, 2, 4, 0.5, 0.0);
        assert_eq!(t[0].0, 0);
        let w: Vec<f32> = t[0].1.clone();
        let expect = [0.75 / 1.75, 0.75 / 1.75, 0.25 / 1.75];
        assert_eq!(w.len(), 3);
        for (a, b) in w.iter().zip(expect) {
            assert!((f64::from(*a) - b).abs() < 1e-7);
        }
        // Output 1 centred at edge 3.0: taps 1..4 with 0.25, 0.75, 0.75 (index 4 dropped).
        assert_eq!(t[1].0, 1);
        assert_eq!(t[1].1.len(), 3);
    }
}
