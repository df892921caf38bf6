//! Samplers: which correspondences form the next minimal sample.
//!
//! * [`WeightedSampler`]: k distinct indices drawn sequentially with probability `w_i / sum w`
//!   (what `torch.multinomial(w, k, replacement=False)` does). Implemented as draws with
//!   replacement from the CDF plus rejection of duplicates (exact for this distribution,
//!   O(k log n)), with Gumbel-top-k (`argtop_k(ln w + Gumbel)`, the same distribution) as the
//!   fallback when rejection stalls (mass concentrated on fewer than k points).
//! * [`ProsacSampler`]: PROSAC (Chum & Matas 2005) over the indices sorted by weight, best
//!   first, ties broken by a seeded random permutation (a stable sort would keep grid order).
//!
//! All randomness comes from [`SplitMix64`] (the generator PoseLib uses), so a seed fixes the
//! whole run bit for bit.

/// SplitMix64 pseudo-random generator.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }
    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) with 53 random bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform integer in [0, n) (n > 0; multiply-shift, bias below 2^-32 for n < 2^32).
    #[inline]
    pub fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

/// A sampler draws `out.len()` distinct indices; `false` when it cannot.
pub trait Sampler {
    /// Fill `out` with distinct indices.
    fn sample(&mut self, rng: &mut SplitMix64, out: &mut [usize]) -> bool;
}

/// Sequential sampling proportional to the weights, without replacement.
#[derive(Debug, Clone)]
pub struct WeightedSampler {
    cdf: Vec<f64>,
    weights: Vec<f64>,
    /// `ln w`, computed on the first Gumbel fallback only (n logarithms are not free).
    logw: Option<Vec<f64>>,
}

impl WeightedSampler {
    /// From non-negative weights with a positive sum (validated by the caller).
    pub fn new(weights: &[f64]) -> Self {
        let mut acc = 0.0;
        let mut cdf: Vec<f64> = weights
            .iter()
            .map(|w| {
                acc += w;
                acc
            })
            .collect();
        if acc > 0.0 {
            cdf.iter_mut().for_each(|c| *c /= acc);
        }
        Self { cdf, weights: weights.to_vec(), logw: None }
    }
}

impl Sampler for WeightedSampler {
    fn sample(&mut self, rng: &mut SplitMix64, out: &mut [usize]) -> bool {
        let n = self.cdf.len();
        let k = out.len();
        if k > n {
            return false;
        }
        let mut got = 0;
        'rounds: for _ in 0..64 {
            for _ in 0..2 * k {
                let u = rng.next_f64();
                let c = self.cdf.partition_point(|&x| x <= u).min(n - 1);
                if !out[..got].contains(&c) {
                    out[got] = c;
                    got += 1;
                    if got == k {
                        break 'rounds;
                    }
                }
            }
        }
        if got == k {
            return true;
        }
        // Gumbel-top-k fallback.
        let weights = &self.weights;
        let logw = self.logw.get_or_insert_with(|| {
            weights.iter().map(|&w| if w > 0.0 { w.ln() } else { f64::NEG_INFINITY }).collect()
        });
        let mut keys: Vec<(f64, usize)> = logw
            .iter()
            .enumerate()
            .map(|(i, &lw)| {
                let u = rng.next_f64().max(f64::MIN_POSITIVE);
                (lw - (-u.ln()).ln(), i)
            })
            .collect();
        keys.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        if keys.get(k - 1).is_none_or(|x| x.0 == f64::NEG_INFINITY) {
            return false;
        }
        for (o, key) in out.iter_mut().zip(&keys) {
            *o = key.1;
        }
        true
    }
}

/// PROSAC over indices sorted by weight (best first).
#[derive(Debug, Clone)]
pub struct ProsacSampler {
    order: Vec<usize>,
    k: usize,
    t: usize,
    n: usize,
    t_n: f64,
    t_n_prime: usize,
}

impl ProsacSampler {
    /// `weights` rank the correspondences; `k` is the sample size; `max_samples` is PROSAC's
    /// T_N (how many samples until the sampler has grown to the whole set).
    pub fn new(weights: &[f64], k: usize, max_samples: usize, rng: &mut SplitMix64) -> Self {
        let n_all = weights.len();
        let tie: Vec<u64> = (0..n_all).map(|_| rng.next_u64()).collect();
        let mut order: Vec<usize> = (0..n_all).collect();
        order.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]).then(tie[a].cmp(&tie[b])));
        let mut t_n = max_samples as f64;
        for i in 0..k.min(n_all) {
            t_n *= (k - i) as f64 / (n_all - i) as f64;
        }
        Self { order, k, t: 0, n: k, t_n, t_n_prime: 1 }
    }
}

impl Sampler for ProsacSampler {
    fn sample(&mut self, rng: &mut SplitMix64, out: &mut [usize]) -> bool {
        let n_all = self.order.len();
        let k = out.len();
        if k != self.k || k > n_all || k == 0 {
            return false;
        }
        self.t += 1;
        if self.t == self.t_n_prime && self.n < n_all {
            let next = self.t_n * (self.n + 1) as f64 / (self.n + 1 - k) as f64;
            self.t_n_prime += (next - self.t_n).ceil().max(1.0) as usize;
            self.t_n = next;
            self.n += 1;
        }
        let (pool, forced) = if self.t_n_prime < self.t || self.n >= n_all {
            (self.n, None)
        } else {
            (self.n - 1, Some(self.n - 1))
        };
        let draw = if forced.is_some() { k - 1 } else { k };
        let mut got = 0;
        while got < draw {
            let c = self.order[rng.below(pool)];
            if !out[..got].contains(&c) {
                out[got] = c;
                got += 1;
            }
        }
        if let Some(f) = forced {
            out[k - 1] = self.order[f];
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_sampler_draws_distinct_and_follows_weights() {
        let w = [0.7, 0.1, 0.1, 0.05, 0.05, 0.0];
        let mut s = WeightedSampler::new(&w);
        let mut rng = SplitMix64::new(1);
        let mut first = [0usize; 6];
        let mut out = [0usize; 3];
        for _ in 0..4000 {
            assert!(s.sample(&mut rng, &mut out));
            assert!(out[0] != out[1] && out[1] != out[2] && out[0] != out[2]);
            assert!(out.iter().all(|&i| i != 5), "zero weight drawn");
            first[out[0]] += 1;
        }
        // The first draw is exactly proportional to w: 0.7 +- 5 sigma.
        let p = first[0] as f64 / 4000.0;
        assert!((p - 0.7).abs() < 5.0 * (0.7f64 * 0.3 / 4000.0).sqrt(), "p = {p}");
    }

    #[test]
    fn weighted_sampler_falls_back_when_mass_is_concentrated() {
        let mut w = vec![1e-300; 10];
        w[0] = 1.0;
        let mut s = WeightedSampler::new(&w);
        let mut out = [0usize; 4];
        assert!(s.sample(&mut SplitMix64::new(3), &mut out));
        let mut sorted = out;
        sorted.sort();
        assert!(sorted.windows(2).all(|p| p[0] != p[1]) && sorted.contains(&0));
        let mut dead = WeightedSampler::new(&[1.0, 0.0, 0.0]);
        assert!(!dead.sample(&mut SplitMix64::new(3), &mut [0usize; 2]));
    }

    #[test]
    fn prosac_starts_with_the_best_ranked() {
        let w: Vec<f64> = (0..100).map(|i| 1.0 / (1.0 + i as f64)).collect();
        let mut rng = SplitMix64::new(9);
        let mut s = ProsacSampler::new(&w, 3, 200_000, &mut rng);
        let mut out = [0usize; 3];
        for _ in 0..20 {
            assert!(s.sample(&mut rng, &mut out));
            assert!(out.iter().all(|&i| i < 40), "{out:?}");
        }
    }
}
