//! PNPB round trip and corruption handling; batched solving is thread-count independent.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{synth, Scene, Synth};
use geloc_corr3d2d::pnpb::record_size;
use geloc_corr3d2d::{
    parse_pnpb, problem_seed, solve, solve_batch, solve_batch_timed, with_threads, write_pnpb,
    PnpInput, PnpbError, PnpbProblem, Pose, RansacConfig,
};

fn to_problem(seed: u64, s: &Synth) -> PnpbProblem {
    let prior = Pose::from_cam2_from_cam1(&s.prior);
    PnpbProblem {
        seed,
        width: 512,
        height: 384,
        stride: 8,
        grid_w: 4,
        grid_h: 3,
        weight_mode: 1,
        outlier_frac: 0.3,
        sigma_px: 0.5,
        k1: s.k,
        k2: s.k,
        r_gt: s.gt.r,
        t_gt: s.gt.t,
        r_prior: prior.r,
        t_prior: prior.t,
        depth: (0..12).map(|i| if i == 5 { f64::NAN } else { 1.0 + i as f64 }).collect(),
        x1: s.points.clone(),
        x2: s.pixels.clone(),
        x2_clean: s.pixels.clone(),
        uv1: s.pixels.iter().map(|p| [p[0].floor(), p[1].floor()]).collect(),
        w: s.weights.clone(),
        is_outlier: s.is_outlier.clone(),
    }
}

fn problems() -> Vec<PnpbProblem> {
    (0..3)
        .map(|i| {
            to_problem(i, &synth(900 + i, 301 + 7 * i as usize, 0.5, 0.3, true, Scene::General))
        })
        .collect()
}

#[test]
fn round_trip_and_sizes() {
    let ps = problems();
    let bytes = write_pnpb(&ps);
    let back = parse_pnpb(&bytes).unwrap();
    assert_eq!(back.len(), 3);
    for (a, b) in ps.iter().zip(&back) {
        assert_eq!(a.x1, b.x1);
        assert_eq!(a.w, b.w);
        assert_eq!(a.is_outlier, b.is_outlier);
        assert_eq!(a.r_prior, b.r_prior);
        assert!(b.depth[5].is_nan() && b.depth[4] == 5.0);
    }
    // Documented record size: 64 + 8 (42 + cells + 10 n) + n, rounded up to 8.
    let n = ps[0].x1.len();
    assert_eq!(record_size(12, n), Some((64 + 8 * (42 + 12 + 10 * n) + n).div_ceil(8) * 8));
    assert_eq!(
        bytes.len(),
        16 + ps.iter().map(|p| record_size(12, p.x1.len()).unwrap()).sum::<usize>()
    );
}

#[test]
fn every_truncation_and_bad_header_is_an_error() {
    let bytes = write_pnpb(&problems()[..1]);
    for cut in (0..bytes.len()).step_by(97).chain([bytes.len() - 1]) {
        assert!(parse_pnpb(&bytes[..cut]).is_err(), "cut {cut} parsed");
    }
    let mut b = bytes.clone();
    b[0] = b'X';
    assert!(matches!(parse_pnpb(&b), Err(PnpbError::BadHeader(_))));
    let mut b = bytes.clone();
    b[4] = 2; // version
    assert!(matches!(parse_pnpb(&b), Err(PnpbError::BadHeader(_))));
    let mut b = bytes.clone();
    b[8..12].copy_from_slice(&u32::MAX.to_le_bytes()); // num_problems
    assert!(matches!(parse_pnpb(&b), Err(PnpbError::BadHeader(_))));
    let mut b = bytes.clone();
    b[16 + 36..16 + 40].copy_from_slice(&1_000_000u32.to_le_bytes()); // n vs record_bytes
    assert!(matches!(parse_pnpb(&b), Err(PnpbError::BadRecord { record: 0, .. })));
    let mut b = bytes.clone();
    b[16 + 28..16 + 32].copy_from_slice(&100_000u32.to_le_bytes()); // grid_w
    assert!(matches!(parse_pnpb(&b), Err(PnpbError::BadRecord { record: 0, .. })));
    let mut b = bytes;
    b[16 + 64 + 8..16 + 64 + 16].copy_from_slice(&0.5f64.to_le_bytes()); // K1[0][1]: skew
    assert!(matches!(parse_pnpb(&b), Err(PnpbError::BadRecord { record: 0, .. })));
}

#[test]
fn batch_matches_sequential_and_is_thread_independent() {
    let data: Vec<Synth> =
        (0..6).map(|i| synth(950 + i, 600, 0.5, 0.5, true, Scene::General)).collect();
    let inputs: Vec<PnpInput<'_>> = data
        .iter()
        .map(|s| PnpInput {
            points: &s.points,
            pixels: &s.pixels,
            weights: &s.weights,
            k: s.k,
            prior: Some(s.prior),
        })
        .collect();
    for cfg in [RansacConfig::paper(), RansacConfig::robust()] {
        let one = with_threads(1, || solve_batch(&inputs, &cfg, 42)).unwrap();
        let two = with_threads(2, || solve_batch(&inputs, &cfg, 42)).unwrap();
        assert_eq!(one, two);
        for (i, r) in one.iter().enumerate() {
            assert_eq!(r, &solve(&inputs[i], &cfg, problem_seed(42, i as u64)));
        }
        let seeds: Vec<u64> = (0..6).map(|i| problem_seed(42, i)).collect();
        let timed = with_threads(2, || solve_batch_timed(&inputs, &seeds, &cfg)).unwrap().unwrap();
        for (t, r) in timed.iter().zip(&one) {
            assert_eq!(&t.outcome, r);
            assert!(t.micros > 0.0);
        }
        assert!(solve_batch_timed(&inputs, &seeds[..5], &cfg).is_err());
    }
}
