//! A stateless keyed permutation of `[0, n)`: a balanced Feistel network over the smallest
//! even number of bits covering `n`, with cycle-walking to stay inside `[0, n)`.
//!
//! Any position maps in O(1) expected time (the bit domain is < 4n, so a walk takes fewer
//! than 4 encryptions on average) and nothing is materialised. The round function is
//! xxh3-64 of (key, round, half), so the permutation depends only on (key, n).

use xxhash_rust::xxh3::xxh3_64_with_seed;

/// Number of Feistel rounds (4 rounds of a balanced network give a pseudorandom permutation;
/// 6 leave margin for the weak round function).
const ROUNDS: u64 = 6;

/// A keyed bijection of `[0, n)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Feistel {
    n: u64,
    half_bits: u32,
    key: u64,
}

impl Feistel {
    /// The permutation of `[0, n)` selected by `key`.
    pub fn new(n: u64, key: u64) -> Self {
        // Smallest b with 2^(2b) >= n (b >= 1).
        let mut half_bits = 1u32;
        while half_bits < 32 && (1u128 << (2 * half_bits)) < u128::from(n) {
            half_bits += 1;
        }
        Self { n, half_bits, key }
    }

    /// The domain size `n`.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Whether the domain is empty.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    fn round(&self, r: u64, x: u64) -> u64 {
        let mut buf = [0u8; 16];
        buf[..8].copy_from_slice(&r.to_le_bytes());
        buf[8..].copy_from_slice(&x.to_le_bytes());
        xxh3_64_with_seed(&buf, self.key) & self.mask()
    }

    fn mask(&self) -> u64 {
        (1u64 << self.half_bits) - 1
    }

    fn encrypt(&self, x: u64) -> u64 {
        let (mut l, mut r) = (x >> self.half_bits, x & self.mask());
        for i in 0..ROUNDS {
            let t = l ^ self.round(i, r);
            l = r;
            r = t;
        }
        (l << self.half_bits) | r
    }

    fn decrypt(&self, y: u64) -> u64 {
        let (mut l, mut r) = (y >> self.half_bits, y & self.mask());
        for i in (0..ROUNDS).rev() {
            let t = r ^ self.round(i, l);
            r = l;
            l = t;
        }
        (l << self.half_bits) | r
    }

    /// The image of `i` (`i < n`; values outside the domain are returned unchanged).
    pub fn apply(&self, i: u64) -> u64 {
        if i >= self.n {
            return i;
        }
        let mut x = self.encrypt(i);
        while x >= self.n {
            x = self.encrypt(x);
        }
        x
    }

    /// The preimage of `j`, so `invert(apply(i)) == i`.
    pub fn invert(&self, j: u64) -> u64 {
        if j >= self.n {
            return j;
        }
        let mut x = self.decrypt(j);
        while x >= self.n {
            x = self.decrypt(x);
        }
        x
    }
}

/// A 64-bit key derived from a list of words (seed, epoch, component, ...), by xxh3.
pub fn derive_key(words: &[u64]) -> u64 {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    xxh3_64_with_seed(&bytes, 0x6765_6c6f_6370_6c6e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn is_a_bijection_for_many_sizes() {
        for n in [0u64, 1, 2, 3, 4, 5, 7, 16, 17, 100, 1000, 4097] {
            let f = Feistel::new(n, 42 + n);
            let mut seen = vec![false; n as usize];
            for i in 0..n {
                let j = f.apply(i);
                assert!(j < n);
                assert!(!seen[j as usize], "n={n} duplicate {j}");
                seen[j as usize] = true;
                assert_eq!(f.invert(j), i);
            }
        }
    }

    #[test]
    fn key_changes_the_order() {
        let a: Vec<u64> = (0..50).map(|i| Feistel::new(50, 1).apply(i)).collect();
        let b: Vec<u64> = (0..50).map(|i| Feistel::new(50, 2).apply(i)).collect();
        assert_ne!(a, b);
        assert_ne!(a, (0..50).collect::<Vec<_>>());
    }

    #[test]
    fn large_domain_lookup() {
        let n = 10_000_000_000u64;
        let f = Feistel::new(n, 7);
        for i in [0, 1, n / 2, n - 1] {
            let j = f.apply(i);
            assert!(j < n);
            assert_eq!(f.invert(j), i);
        }
    }
}
