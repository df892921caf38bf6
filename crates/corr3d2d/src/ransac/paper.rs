//! `paper` mode: GeLoc3R algorithm 1, literally.
//!
//! For `max_iterations` (50) iterations: draw `sample_size` (6) distinct correspondences with
//! probability `w_i / sum w` ([`WeightedSampler`]); EPnP on them; count inliers (positive depth
//! in camera 2 and reprojection error < `threshold_px`); score = `N_inliers + beta *
//! exp(-||P_cand - P_reg||_F / tau)` over the 3x4 `[R|t]`; keep the candidate when its score is
//! strictly greater than the best so far (ties keep the first). No refinement, no early stop.
//!
//! The only implementation choices: f64 throughout, and EPnP with its planar case (the paper
//! says "EPnP"; OpenCV's EPnP, used by the NumPy reference, lacks the planar case). A sample
//! for which EPnP fails (degenerate) yields no candidate but still counts as an iteration.

use crate::ransac::consensus::Consensus;
use crate::ransac::estimator::{Data, EpnpEstimator, Estimator};
use crate::ransac::sampler::{Sampler, SplitMix64, WeightedSampler};
use crate::ransac::{Found, PnpInput, RansacConfig, StopReason};
use crate::Pose;

/// Run algorithm 1; `None` when no iteration produced a finite hypothesis.
pub(crate) fn run(
    input: &PnpInput<'_>,
    cfg: &RansacConfig,
    prior: Option<Pose>,
    seed: u64,
) -> Option<Found> {
    let data = Data { k: &input.k, points: input.points, pixels: input.pixels };
    let cons = Consensus::new(data, input.weights, cfg.threshold_px, prior, cfg.beta, cfg.tau);
    let mut est = EpnpEstimator::new(data, cfg.sample_size);
    let mut sampler = WeightedSampler::new(input.weights);
    let samples =
        |rng: &mut SplitMix64, s: &mut WeightedSampler, out: &mut [usize]| s.sample(rng, out);
    run_with(cfg, &cons, &mut est, |rng, out| samples(rng, &mut sampler, out), seed)
}

/// The loop of algorithm 1 with an explicit sample source (used to feed fixed index sets).
pub fn run_with<E: Estimator>(
    cfg: &RansacConfig,
    cons: &Consensus,
    est: &mut E,
    mut next_sample: impl FnMut(&mut SplitMix64, &mut [usize]) -> bool,
    seed: u64,
) -> Option<Found> {
    let mut rng = SplitMix64::new(seed);
    let mut sample = vec![0usize; est.sample_size()];
    let mut cands = Vec::with_capacity(4);
    let mut best: Option<(f64, Pose)> = None;
    for _ in 0..cfg.max_iterations {
        if !next_sample(&mut rng, &mut sample) {
            continue;
        }
        est.estimate(&sample, &mut cands);
        for cand in &cands {
            if !cand.is_finite() {
                continue;
            }
            // The prior term is known before counting, so counting can stop as soon as the
            // candidate provably cannot score strictly higher than the best (exact).
            let prior = cons.prior_term(cand);
            let need = match &best {
                Some((b, _)) if *b - prior >= 0.0 => (*b - prior).floor() as usize + 1,
                _ => 0,
            };
            let Some(count) = cons.count_at_least(cand, need) else { continue };
            let score = count as f64 + prior;
            if best.as_ref().is_none_or(|(b, _)| score > *b) {
                best = Some((score, *cand));
            }
        }
    }
    best.map(|(_, pose)| Found {
        pose,
        iterations: cfg.max_iterations,
        stop: StopReason::MaxIterations,
    })
}
