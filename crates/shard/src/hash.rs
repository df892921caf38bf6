//! XXH3-64 (seed 0), the digest of every record, footer and file of the format
//! (docs/FORMAT.md): one-shot ([`xxh3_64`]) and streaming ([`Xxh3`]).
//!
//! Backed by `twox-hash`, which picks its AVX2 or SSE2 kernel at run time (`xxhash-rust`
//! fixes the kernel at compile time, and the baseline x86-64 target gives it SSE2 only:
//! about 1.4x slower on long inputs here). The values are XXH3's, whichever kernel runs;
//! the tests check them against `xxhash-rust`, an independent implementation.

use std::hash::Hasher;

/// XXH3-64 of `bytes`.
#[inline]
pub fn xxh3_64(bytes: &[u8]) -> u64 {
    twox_hash::XxHash3_64::oneshot(bytes)
}

/// Streaming XXH3-64: [`Xxh3::digest`] of the concatenation of every [`Xxh3::update`].
#[derive(Clone, Default)]
pub struct Xxh3(twox_hash::XxHash3_64);

impl std::fmt::Debug for Xxh3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Xxh3")
    }
}

impl Xxh3 {
    /// An empty hash state.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `bytes`.
    #[inline]
    pub fn update(&mut self, bytes: &[u8]) {
        self.0.write(bytes);
    }

    /// The digest of everything appended so far (the state stays usable).
    pub fn digest(&self) -> u64 {
        self.0.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bytes of every length up to 4 KiB and a few long ones (XXH3 has separate paths at 16,
    /// 128, 240 bytes and per 1 KiB block), one-shot and split at pseudo-random points.
    #[test]
    fn equals_xxhash_rust_one_shot_and_streaming() {
        let data: Vec<u8> =
            (0..300_000u64).map(|i| (i.wrapping_mul(0x9e37_79b9) >> 7) as u8).collect();
        let mut lens: Vec<usize> = (0..=4096).collect();
        lens.extend([65_535, 65_536, 100_003, 300_000]);
        let mut cut = 0x2545_f491_u64;
        for n in lens {
            let b = &data[..n];
            let want = xxhash_rust::xxh3::xxh3_64(b);
            assert_eq!(xxh3_64(b), want, "length {n}");
            let mut h = Xxh3::new();
            let mut rest = b;
            while !rest.is_empty() {
                cut ^= cut << 13;
                cut ^= cut >> 7;
                cut ^= cut << 17;
                let k = (cut as usize % 700).min(rest.len());
                h.update(&rest[..k]);
                rest = &rest[k..];
            }
            assert_eq!(h.digest(), want, "length {n}, streamed");
        }
        assert_eq!(xxh3_64(b""), 0x2d06_8005_38d3_94c2);
    }
}
