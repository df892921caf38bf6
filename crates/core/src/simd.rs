//! Run-time CPU dispatch for hot loops: [`dispatch`] runs a closure compiled for AVX2 + FMA
//! (x86-64) when the CPU has them, and the baseline build otherwise.
//!
//! The release build targets baseline x86-64 (SSE2), so that one binary runs on every node of
//! a cluster. Loops that the compiler vectorises (f64 edge functions of the rasteriser,
//! projections, depth sanitising) run up to twice as wide with AVX2. [`dispatch`] gives them
//! that width without a second binary: the closure is inlined into a function compiled with
//! `#[target_feature(enable = "avx2,fma,...")]`, so its body (and every `#[inline]` helper it
//! calls) is code-generated for those features.
//!
//! **Results do not depend on the path.** Rust never contracts `a * b + c` into a fused
//! multiply-add and never reassociates floating-point arithmetic, so enabling FMA or wider
//! vectors changes only the instructions, not one rounding: every f32 / f64 result is
//! bit-identical on both paths (tests compare them; callers whose output lands in a store
//! test that too). Integer code is identical by construction.
//!
//! `GELOC_SIMD=off` (read once per process) forces the baseline path, for debugging and for
//! measuring what the wide path buys.
//!
//! Only code *inlined* into the dispatching function gets the features, so mark the closure
//! `#[inline(always)]` (an attribute on a closure argument is stable Rust) and keep the hot
//! loop inside it or in `#[inline(always)]` functions it calls:
//!
//! ```
//! let xs = vec![1.5f64; 1000];
//! let sum: f64 = geloc_core::simd::dispatch(
//!     #[inline(always)]
//!     || xs.iter().map(|x| x * x).sum(),
//! );
//! assert_eq!(sum, 2250.0);
//! ```
//!
//! Without the attribute LLVM may keep the closure out of line, compiled for the baseline.
//!
//! **In-place updates: [`update_blocks`].** A loop such as
//! `for v in xs { *v = if keep(*v) { *v } else { 0.0 } }` stores, at each address, a select
//! between a constant and the value just loaded from that address. With AVX, LLVM's x86
//! back end turns that into a masked store (`vmaskmovps`: store only the lanes that change),
//! which AMD Zen cores execute microcoded, far slower than a plain store: such loops took
//! about 90% of their time on that one instruction (perf, StaticThings3D's background mask).
//! [`update_blocks`] hands the loop a stack copy of each block to read from, so the stored
//! value comes from another address and the store stays a plain vector store.

use std::sync::OnceLock;

/// Whether the wide (AVX2 + FMA) path is used: the CPU has the features and `GELOC_SIMD` is not
/// `off`.
pub fn wide_available() -> bool {
    static WIDE: OnceLock<bool> = OnceLock::new();
    *WIDE.get_or_init(|| {
        let off = std::env::var("GELOC_SIMD").is_ok_and(|v| v.eq_ignore_ascii_case("off"));
        !off && cpu_has_wide()
    })
}

/// Whether this CPU has the features of the wide path (ignoring `GELOC_SIMD`).
pub fn cpu_has_wide() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("bmi1")
            && std::arch::is_x86_feature_detected!("bmi2")
            && std::arch::is_x86_feature_detected!("lzcnt")
            && std::arch::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `f` on the wide path when [`wide_available`], else as compiled (module docs).
#[inline(always)]
pub fn dispatch<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if wide_available() {
        // SAFETY: `wide` only calls `f` (safe code) in a function compiled with the features
        // that `wide_available` has just confirmed the CPU supports, which is the only
        // requirement of calling a `#[target_feature]` function.
        #[allow(unsafe_code)]
        return unsafe { wide(f) };
    }
    f()
}

/// Runs `f` on the wide path if the CPU has it (ignoring `GELOC_SIMD`); `None` otherwise.
/// For tests that compare the two paths.
pub fn force_wide<R>(f: impl FnOnce() -> R) -> Option<R> {
    #[cfg(target_arch = "x86_64")]
    if cpu_has_wide() {
        // SAFETY: as in `dispatch`: the features were checked just above.
        #[allow(unsafe_code)]
        return Some(unsafe { wide(f) });
    }
    let _ = f;
    None
}

/// Elements per block of [`update_blocks`] (a 1 KiB stack copy for f32: stays in L1).
pub const UPDATE_BLOCK: usize = 256;

/// Rewrites `data` in place block by block: `f(offset, block, copy)` gets each block of at
/// most [`UPDATE_BLOCK`] elements starting at element `offset`, and a copy of its old values
/// to read from, and writes the new values into `block` (module docs: reading the copy keeps
/// the stores plain on AVX2). Inline it into the caller's [`dispatch`] closure; `f` should be
/// `#[inline(always)]` too.
#[inline(always)]
pub fn update_blocks<T: Copy + Default>(data: &mut [T], mut f: impl FnMut(usize, &mut [T], &[T])) {
    let mut copy = [T::default(); UPDATE_BLOCK];
    for (i, block) in data.chunks_mut(UPDATE_BLOCK).enumerate() {
        let old = &mut copy[..block.len()];
        old.copy_from_slice(block);
        f(i * UPDATE_BLOCK, block, old);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
#[allow(unsafe_code)]
#[inline]
unsafe fn wide<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vectorisable f64 loop with products, sums and a division: both paths must agree
    /// bit for bit.
    fn kernel(xs: &[f64]) -> Vec<f64> {
        xs.iter().map(|&x| (x * 1.000_000_1 + 0.3) * x - 1.0 / (x + 2.0)).collect()
    }

    #[test]
    fn both_paths_give_bit_identical_floats() {
        let xs: Vec<f64> = (0..4099).map(|i| f64::from(i) * 0.123_456_789 - 17.0).collect();
        let base = kernel(&xs);
        let via_dispatch = dispatch(
            #[inline(always)]
            || kernel(&xs),
        );
        assert_eq!(base.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), {
            via_dispatch.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        });
        if let Some(w) = force_wide(|| kernel(&xs)) {
            assert!(w.iter().zip(&base).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn wide_path_matches_the_cpu() {
        // `force_wide` runs exactly when the CPU has the features.
        assert_eq!(force_wide(|| 1).is_some(), cpu_has_wide());
        if !cpu_has_wide() {
            assert!(!wide_available());
        }
    }

    #[test]
    fn update_blocks_sees_old_values_and_offsets() {
        // 3 full blocks and a partial one; each element becomes old value + its offset.
        let n = 3 * UPDATE_BLOCK + 17;
        let mut xs: Vec<u64> = (0..n as u64).map(|i| i * 3).collect();
        let mut offsets = Vec::new();
        update_blocks(&mut xs, |off, block, old| {
            offsets.push((off, block.len()));
            for (j, (v, &o)) in block.iter_mut().zip(old).enumerate() {
                *v = o + (off + j) as u64;
            }
        });
        assert!(xs.iter().enumerate().all(|(i, &v)| v == 4 * i as u64));
        let u = UPDATE_BLOCK;
        assert_eq!(offsets, vec![(0, u), (u, u), (2 * u, u), (3 * u, 17)]);
        let mut empty: Vec<f32> = Vec::new();
        update_blocks(&mut empty, |_, _, _| panic!("no block for an empty slice"));
    }
}
