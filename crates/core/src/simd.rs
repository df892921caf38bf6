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
}
