//! Procedural surface textures: checkers, stripes and value noise.
//!
//! A texture maps 2D surface coordinates (metres, see [`crate::primitives::Hit::uv`]) to a
//! linear RGB colour in [0, 1]. Every pattern is a pure function of its parameters and the
//! coordinates (integer hashing, no global state), so renders are identical on any thread.
//! All patterns are modulated by a fine value-noise grain so that images carry structure
//! everywhere (useful for later image-based checks such as feature matching).

/// A linear RGB colour, components in [0, 1].
pub type Rgb = [f64; 3];

/// The geometric pattern of a [`Texture`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pattern {
    /// Checkerboard with square cells of side `cell` metres.
    Checker {
        /// Cell side, metres (> 0).
        cell: f64,
    },
    /// Parallel stripes of period `period` metres, direction rotated by `angle` radians.
    Stripes {
        /// Stripe period, metres (> 0).
        period: f64,
        /// Stripe direction, radians from the u axis.
        angle: f64,
    },
    /// Three-octave value noise with lattice spacing `cell` metres.
    Noise {
        /// Lattice spacing of the coarsest octave, metres (> 0).
        cell: f64,
        /// Noise seed.
        seed: u32,
    },
}

/// A two-colour procedural texture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Texture {
    /// The pattern choosing between `a` and `b`.
    pub pattern: Pattern,
    /// First colour.
    pub a: Rgb,
    /// Second colour.
    pub b: Rgb,
    /// Seed of the fine grain that modulates every pattern.
    pub grain_seed: u32,
}

impl Texture {
    /// Colour at surface coordinates `uv` (metres).
    pub fn color(&self, uv: [f64; 2]) -> Rgb {
        let [u, v] = uv;
        let m = match self.pattern {
            Pattern::Checker { cell } => {
                let parity = (u / cell).floor() as i64 + (v / cell).floor() as i64;
                if parity.rem_euclid(2) == 0 {
                    0.0
                } else {
                    1.0
                }
            }
            Pattern::Stripes { period, angle } => {
                let s = u * angle.cos() + v * angle.sin();
                if (s / period).floor() as i64 % 2 == 0 {
                    0.0
                } else {
                    1.0
                }
            }
            Pattern::Noise { cell, seed } => fractal_noise(u / cell, v / cell, seed),
        };
        // Fine grain at 2 cm, amplitude +-12 %.
        let grain = 0.88 + 0.24 * value_noise(u / 0.02, v / 0.02, self.grain_seed);
        let mut out = [0.0; 3];
        for (k, o) in out.iter_mut().enumerate() {
            *o = ((self.a[k] * (1.0 - m) + self.b[k] * m) * grain).clamp(0.0, 1.0);
        }
        out
    }
}

/// Three octaves of value noise, result in [0, 1].
pub fn fractal_noise(x: f64, y: f64, seed: u32) -> f64 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut freq = 1.0;
    let mut norm = 0.0;
    for octave in 0..3u32 {
        sum += amp * value_noise(x * freq, y * freq, seed.wrapping_add(octave.wrapping_mul(7919)));
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}

/// Smoothly interpolated lattice noise in [0, 1] (one octave).
pub fn value_noise(x: f64, y: f64, seed: u32) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let (tx, ty) = (smooth(x - fx), smooth(y - fy));
    let c00 = lattice(ix, iy, seed);
    let c10 = lattice(ix.wrapping_add(1), iy, seed);
    let c01 = lattice(ix, iy.wrapping_add(1), seed);
    let c11 = lattice(ix.wrapping_add(1), iy.wrapping_add(1), seed);
    let top = c00 + (c10 - c00) * tx;
    let bottom = c01 + (c11 - c01) * tx;
    top + (bottom - top) * ty
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Hash of a lattice point to [0, 1] (splitmix64 finaliser).
fn lattice(ix: i64, iy: i64, seed: u32) -> f64 {
    let mut z = (ix as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(u64::from(seed).wrapping_mul(0x1656_67B1_9E37_79F9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_and_continuous() {
        let mut prev = value_noise(0.0, 0.3, 5);
        for i in 1..2000 {
            let x = i as f64 * 0.001;
            let n = value_noise(x, 0.3, 5);
            assert!((0.0..=1.0).contains(&n));
            assert!((n - prev).abs() < 0.01, "jump at x={x}: {prev} -> {n}");
            prev = n;
        }
        assert_ne!(value_noise(0.5, 0.5, 1), value_noise(0.5, 0.5, 2));
    }

    #[test]
    fn checker_alternates() {
        let t = Texture {
            pattern: Pattern::Checker { cell: 1.0 },
            a: [0.0; 3],
            b: [1.0; 3],
            grain_seed: 0,
        };
        let c0 = t.color([0.5, 0.5])[0];
        let c1 = t.color([1.5, 0.5])[0];
        let c2 = t.color([1.5, 1.5])[0];
        assert!(c0 < 0.01 && c1 > 0.8 && c2 < 0.01, "{c0} {c1} {c2}");
    }
}
