//! Run-time CPU dispatch for hot loops: [`dispatch`] runs a closure compiled for AVX-512 (x86-64
//! with AVX-512 F, BW, VL, DQ and CD) or for AVX2 + FMA when the CPU has them, and the
//! baseline build otherwise.
//!
//! The release build targets baseline x86-64 (SSE2), so that one binary runs on every node of
//! a cluster. Loops that the compiler vectorises (f64 edge functions of the rasteriser,
//! projections, depth sanitising, the bilinear remap's weighted sums) run two to four times as
//! wide on the wide paths. [`dispatch`] gives them that width without a second binary: the
//! closure is inlined into a function compiled with `#[target_feature(enable =
//! "avx2,fma,...")]` (or that and `avx512f,...`), so its body (and every `#[inline]` helper it
//! calls) is code-generated for those features.
//!
//! **Results do not depend on the path.** Rust never contracts `a * b + c` into a fused
//! multiply-add and never reassociates floating-point arithmetic, so enabling FMA or wider
//! vectors changes only the instructions, not one rounding: every f32 / f64 result is
//! bit-identical on every path (tests compare them; callers whose output lands in a store
//! test that too). Integer code is identical by construction.
//!
//! `GELOC_SIMD` (read once per process) caps the path: `off` forces the baseline, `avx2` the
//! AVX2 path at most, for debugging and for measuring what each path buys. (valgrind does not
//! run AVX-512 code: under it, use `GELOC_SIMD=avx2`.)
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

/// The code paths of [`dispatch`], narrowest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Path {
    /// The baseline build (x86-64: SSE2).
    Baseline,
    /// AVX2 + FMA (and BMI1, BMI2, LZCNT, POPCNT).
    Avx2,
    /// The AVX2 path's features and AVX-512 F, BW, VL, DQ, CD.
    Avx512,
}

/// The path [`dispatch`] takes: the widest the CPU has, capped by `GELOC_SIMD` (`off`: the
/// baseline, `avx2`: at most AVX2; read once per process).
pub fn path() -> Path {
    static PATH: OnceLock<Path> = OnceLock::new();
    *PATH.get_or_init(|| {
        let cap = match std::env::var("GELOC_SIMD").map(|v| v.to_ascii_lowercase()).as_deref() {
            Ok("off") => Path::Baseline,
            Ok("avx2") => Path::Avx2,
            _ => Path::Avx512,
        };
        cpu_path().min(cap)
    })
}

/// The widest path this CPU has (ignoring `GELOC_SIMD`).
pub fn cpu_path() -> Path {
    if cpu_has_wide512() {
        Path::Avx512
    } else if cpu_has_wide() {
        Path::Avx2
    } else {
        Path::Baseline
    }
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

/// Whether this CPU has the features of the AVX-512 path (ignoring `GELOC_SIMD`).
pub fn cpu_has_wide512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        cpu_has_wide()
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512cd")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `f` on the path of [`path`] (module docs).
#[inline(always)]
pub fn dispatch<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    match path() {
        // SAFETY: `wide512` and `wide` only call `f` (safe code) in a function compiled with
        // the features that `path` has confirmed the CPU supports (`cpu_path`), which is the
        // only requirement of calling a `#[target_feature]` function.
        #[allow(unsafe_code)]
        Path::Avx512 => return unsafe { wide512(f) },
        // SAFETY: as above.
        #[allow(unsafe_code)]
        Path::Avx2 => return unsafe { wide(f) },
        Path::Baseline => {}
    }
    f()
}

/// Runs `f` on the AVX2 path if the CPU has it (ignoring `GELOC_SIMD`); `None` otherwise.
/// For tests that compare the paths.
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

/// Runs `f` on the AVX-512 path if the CPU has it (ignoring `GELOC_SIMD`); `None` otherwise.
/// For tests that compare the paths.
pub fn force_wide512<R>(f: impl FnOnce() -> R) -> Option<R> {
    #[cfg(target_arch = "x86_64")]
    if cpu_has_wide512() {
        // SAFETY: as in `dispatch`: the features were checked just above.
        #[allow(unsafe_code)]
        return Some(unsafe { wide512(f) });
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

#[cfg(target_arch = "x86_64")]
#[target_feature(
    enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt,avx512f,avx512bw,avx512vl,avx512dq,avx512cd"
)]
#[allow(unsafe_code)]
#[inline]
unsafe fn wide512<R>(f: impl FnOnce() -> R) -> R {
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
        if let Some(w) = force_wide512(|| kernel(&xs)) {
            assert!(w.iter().zip(&base).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn wide_paths_match_the_cpu() {
        // `force_wide` / `force_wide512` run exactly when the CPU has the features.
        assert_eq!(force_wide(|| 1).is_some(), cpu_has_wide());
        assert_eq!(force_wide512(|| 1).is_some(), cpu_has_wide512());
        assert!(!cpu_has_wide512() || cpu_has_wide(), "AVX-512 path implies the AVX2 one");
        assert!(path() <= cpu_path());
        if !cpu_has_wide() {
            assert_eq!(path(), Path::Baseline);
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
