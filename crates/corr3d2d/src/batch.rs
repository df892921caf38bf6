//! Batched solving: many problems in parallel with rayon, deterministic per-problem seeds.
//!
//! Problem `i` is solved with seed [`problem_seed`]`(base_seed, i)` whatever the thread count
//! or scheduling, and results come back in input order, so the output is identical for 1 or N
//! threads. Each problem allocates O(n) (its inlier mask and sampler tables); nothing scales
//! with the batch beyond the result vector.

use std::time::Instant;

use rayon::prelude::*;

use crate::ransac::sampler::SplitMix64;
use crate::{solve, Corr3d2dError, PnpInput, PnpOutcome, RansacConfig};

/// The seed of problem `index` in a batch seeded with `base_seed`.
pub fn problem_seed(base_seed: u64, index: u64) -> u64 {
    let mut r = SplitMix64::new(base_seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
    r.next_u64()
}

/// A solved batch entry with its wall time.
#[derive(Debug, Clone, PartialEq)]
pub struct Timed {
    /// The outcome of [`solve`].
    pub outcome: Result<PnpOutcome, Corr3d2dError>,
    /// Wall time of the solve, microseconds.
    pub micros: f64,
}

/// Solve every input on the current rayon pool (see [`with_threads`]), in input order.
pub fn solve_batch(
    inputs: &[PnpInput<'_>],
    cfg: &RansacConfig,
    base_seed: u64,
) -> Vec<Result<PnpOutcome, Corr3d2dError>> {
    inputs
        .par_iter()
        .enumerate()
        .map(|(i, inp)| solve(inp, cfg, problem_seed(base_seed, i as u64)))
        .collect()
}

/// As [`solve_batch`] with explicit seeds (e.g. the problem ids of a file) and wall times.
pub fn solve_batch_timed(
    inputs: &[PnpInput<'_>],
    seeds: &[u64],
    cfg: &RansacConfig,
) -> Result<Vec<Timed>, Corr3d2dError> {
    if seeds.len() != inputs.len() {
        return Err(Corr3d2dError::LengthMismatch {
            what: "seeds",
            expected: inputs.len(),
            got: seeds.len(),
        });
    }
    Ok(inputs
        .par_iter()
        .zip(seeds.par_iter())
        .map(|(inp, &seed)| {
            let t0 = Instant::now();
            let outcome = solve(inp, cfg, seed);
            Timed { outcome, micros: t0.elapsed().as_secs_f64() * 1e6 }
        })
        .collect())
}

/// Run `f` on a dedicated rayon pool of `threads` threads (0 = rayon's default).
pub fn with_threads<T: Send>(
    threads: usize,
    f: impl FnOnce() -> T + Send,
) -> Result<T, Corr3d2dError> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|_| {
        Corr3d2dError::InvalidConfig {
            field: "threads",
            value: threads.to_string(),
            reason: "the rayon thread pool failed to start",
        }
    })?;
    Ok(pool.install(f))
}
