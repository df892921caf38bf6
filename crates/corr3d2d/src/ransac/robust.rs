//! `robust` mode (the default): same inputs and outputs as `paper`, with the changes the
//! anchors (`ransac-anchors.md`) show are needed. Differences from `paper` and why:
//!
//! 1. **Minimal solver**: P3P (Lambda Twist, 3 points, up to 4 hypotheses) instead of 6-point
//!    EPnP. A 3-point sample is clean far more often (1-(1-e^3)^50 vs 1-(1-e^6)^50: 33 % vs
//!    0.3 % at 80 % outliers) and three points are always coplanar, so coplanar scenes do not
//!    break it. With `sample_size >= 4` the planar-safe solver is used instead of EPnP.
//! 2. **Sampling**: proportional to w as in the paper, or PROSAC over the weight ranking when
//!    `prosac` is set.
//! 3. **Selection**: more inliers wins; equal counts go to the lower MSAC cost (PoseLib,
//!    COLMAP), not to the prior term (which, with beta = 0.5, only ever breaks ties).
//! 4. **Local optimisation**: whenever the best hypothesis improves and has more than
//!    chance-level support (>= max(2k, n/50) inliers), LM with a truncated loss at the
//!    threshold over all points (PoseLib's LO), kept if it is better by the rule above.
//!    The best minimal hypothesis alone is ~10x less accurate (anchors 2.4).
//! 5. **Prior as a hypothesis**: when the loop ran all its iterations without reaching the
//!    confidence (a hard problem), the prior is refined with a coarse-to-fine truncated-loss LM
//!    (thresholds 32, 16, 8, 4, 2, 1 times `threshold_px`, the first four on every 4th
//!    correspondence) and competes like any other hypothesis. A 1-5 deg prior puts inliers 8-40 px away, outside a 2 px consensus, so
//!    scoring it as is (PoseLib `initial_pose`) helps little; the graduated refinement pulls
//!    it in. A bad prior just loses.
//! 6. **Early stop**: after `min_iterations`, stop when a clean sample has been drawn with
//!    probability `confidence`, estimating the clean-sample probability from the best
//!    hypothesis (inlier weight mass^k for weighted sampling, inlier ratio^k for PROSAC).
//! 7. **Final refit**: LM (squared loss) on the inliers, repeated while the inlier set grows
//!    (at most 3 rounds), each kept only if it does not lose inliers (OpenCV's unguarded refit
//!    is its planar failure, anchors 1.6.3).

use crate::pnp::refine::{refine, Loss, RefineConfig};
use crate::ransac::consensus::{Consensus, Support};
use crate::ransac::estimator::{Data, Estimator, P3pEstimator, PlanarSafeEstimator};
use crate::ransac::sampler::{ProsacSampler, Sampler, SplitMix64, WeightedSampler};
use crate::ransac::{Found, PnpInput, RansacConfig, StopReason};
use crate::Pose;

/// PROSAC's T_N (samples until the sampler reaches the full set), as in Chum & Matas.
const PROSAC_MAX_SAMPLES: usize = 200_000;

#[derive(Debug, Clone, Copy)]
struct Best {
    pose: Pose,
    sup: Support,
}

fn better(a: &Support, b: Option<&Best>) -> bool {
    match b {
        None => true,
        Some(b) => {
            a.num_inliers > b.sup.num_inliers
                || (a.num_inliers == b.sup.num_inliers && a.msac < b.sup.msac)
        }
    }
}

/// Run robust mode; `None` when no finite hypothesis was found.
pub(crate) fn run(
    input: &PnpInput<'_>,
    cfg: &RansacConfig,
    prior: Option<Pose>,
    seed: u64,
) -> Option<Found> {
    let data = Data { k: &input.k, points: input.points, pixels: input.pixels };
    let cons = Consensus::new(data, input.weights, cfg.threshold_px, prior, cfg.beta, cfg.tau);
    let mut rng = SplitMix64::new(seed);
    let mut sampler: Box<dyn Sampler> = if cfg.prosac {
        Box::new(ProsacSampler::new(input.weights, cfg.sample_size, PROSAC_MAX_SAMPLES, &mut rng))
    } else {
        Box::new(WeightedSampler::new(input.weights))
    };
    let mut est: Box<dyn Estimator> = if cfg.sample_size == 3 {
        Box::new(P3pEstimator::new(data))
    } else {
        Box::new(PlanarSafeEstimator::new(data, cfg.sample_size))
    };
    // LO precision matters little (the final refit follows): a looser relative tolerance.
    let lo_cfg = RefineConfig {
        max_iterations: 25,
        loss: Loss::Truncated { threshold: cfg.threshold_px },
        rel_tol: 1e-6,
        ..RefineConfig::default()
    };
    // LO on hypotheses with chance-level support is wasted work (a random pose collects a few
    // outliers); a hypothesis from a clean sample has far more.
    let lo_min_support = (2 * cfg.sample_size).max(input.points.len() / 50);
    let lo = |pose: &Pose| refine(pose, &input.k, input.points, input.pixels, None, &lo_cfg).0;

    let mut best: Option<Best> = None;
    let consider = |pose: Pose, best: &mut Option<Best>| -> bool {
        if !pose.is_finite() {
            return false;
        }
        let need = best.as_ref().map_or(0, |b| b.sup.num_inliers);
        let Some(sup) = cons.support_at_least(&pose, need) else { return false };
        if better(&sup, best.as_ref()) {
            *best = Some(Best { pose, sup });
            true
        } else {
            false
        }
    };

    let k = cfg.sample_size;
    let n = input.points.len() as f64;
    let mut sample = vec![0usize; k];
    let mut cands = Vec::with_capacity(4);
    let mut iterations = 0;
    let mut stop = StopReason::MaxIterations;
    for it in 0..cfg.max_iterations {
        iterations = it + 1;
        if sampler.sample(&mut rng, &mut sample) {
            est.estimate(&sample, &mut cands);
            for cand in &cands {
                if consider(*cand, &mut best)
                    && cfg.local_optimisation
                    && best.as_ref().is_some_and(|b| b.sup.num_inliers >= lo_min_support)
                {
                    let refined = lo(cand);
                    consider(refined, &mut best);
                }
            }
        }
        if cfg.confidence < 1.0 && iterations >= cfg.min_iterations {
            if let Some(b) = &best {
                let eps =
                    if cfg.prosac { b.sup.num_inliers as f64 / n } else { b.sup.inlier_weight };
                let p_clean = eps.clamp(0.0, 1.0).powi(k as i32);
                let fail = (1.0 - p_clean).powi(iterations as i32);
                if fail <= 1.0 - cfg.confidence {
                    stop = StopReason::Confident;
                    break;
                }
            }
        }
    }

    if cfg.prior_hypothesis && stop == StopReason::MaxIterations {
        if let Some(p) = prior {
            // Coarse stages on every 4th correspondence (a fixed subset), fine ones on all.
            let sub: Vec<usize> = (0..input.points.len()).step_by(4).collect();
            let mut pose = p;
            for f in [32.0, 16.0, 8.0, 4.0, 2.0, 1.0] {
                let c = RefineConfig {
                    max_iterations: 5,
                    loss: Loss::Truncated { threshold: f * cfg.threshold_px },
                    rel_tol: 1e-6,
                    ..RefineConfig::default()
                };
                let idx = (f > 2.0).then_some(sub.as_slice());
                pose = refine(&pose, &input.k, input.points, input.pixels, idx, &c).0;
            }
            consider(p, &mut best);
            consider(pose, &mut best);
        }
    }

    let mut best = best?;
    if cfg.final_refit {
        let refit_cfg = RefineConfig { max_iterations: 30, ..RefineConfig::default() };
        for _ in 0..3 {
            let mask = cons.inlier_mask(&best.pose);
            let idx: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
            if idx.len() < 6 {
                break;
            }
            let (pose, _) =
                refine(&best.pose, &input.k, input.points, input.pixels, Some(&idx), &refit_cfg);
            if !pose.is_finite() {
                break;
            }
            let sup = cons.support(&pose);
            if sup.num_inliers < best.sup.num_inliers {
                break;
            }
            let grew = sup.num_inliers > best.sup.num_inliers;
            best = Best { pose, sup };
            if !grew {
                break;
            }
        }
    }
    Some(Found { pose: best.pose, iterations, stop })
}
