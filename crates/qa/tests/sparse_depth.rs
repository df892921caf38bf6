#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The sparse-depth policy (docs/QA.md): views whose grid depth is sparse (lidar-like: valid
//! grid points rarely have valid neighbours) are tested against the grid cell a point lands
//! in (the trainer's test) instead of a four-corner interpolation, and their pair-table
//! overlaps are not compared (`table_mismatch` needs dense depth in both views). Dense views
//! keep the interpolating test and the comparison. Faults stay visible on sparse views.

use geloc_core::DepthMap;
use geloc_qa::check::TableEntry;
use geloc_qa::{check_pair, Flag, GridView, QaConfig};
use geloc_synth::{Rig, Scene, SceneSpec};

/// Whether lidar-like sparse depth keeps pixel (u, v): a hash keeps about a quarter.
fn kept(u: usize, v: usize) -> bool {
    let h = (u as u64).wrapping_mul(2_654_435_761) ^ (v as u64).wrapping_mul(40_503 * 97);
    (h >> 7) % 4 == 0
}

/// Views `i` and `j` of an orbit scene; depth made sparse when `sparse`, view j's depth
/// scaled by `scale_b`.
fn pair(i: usize, j: usize, sparse: bool, scale_b: f32) -> (GridView, GridView) {
    let sc = Scene::generate(&SceneSpec::new(Rig::Orbit, 8, 512, 384, 7)).unwrap();
    let view = |n: usize, scale: f32| {
        let f = sc.render_frame(n).unwrap();
        let (w, h) = (f.width, f.height);
        let data: Vec<f32> = f
            .depth
            .data()
            .iter()
            .enumerate()
            .map(|(p, &z)| if !sparse || kept(p % w, p / w) { z * scale } else { 0.0 })
            .collect();
        let d = DepthMap::from_f32(w, h, data).unwrap().0;
        let key = format!("orbit/scene0/{n:06}");
        GridView::from_depth(&key, w, h, f.intrinsics, f.world_from_cam, true, Some(&d)).unwrap()
    };
    (view(i, 1.0), view(j, scale_b))
}

#[test]
fn dense_fraction_separates_sparse_from_dense() {
    let (a, _) = pair(0, 1, false, 1.0);
    let (s, _) = pair(0, 1, true, 1.0);
    let valid = |v: &GridView| v.num_valid() as f64 / v.valid.len() as f64;
    println!(
        "dense view: {:.3} of the grid valid, dense fraction {:.3}; sparse view: {:.3} valid, \
         dense fraction {:.3}",
        valid(&a),
        a.dense_fraction(),
        valid(&s),
        s.dense_fraction()
    );
    assert!(a.dense_fraction() > 0.8);
    assert!(s.dense_fraction() < 0.1);
    assert!(valid(&s) > 0.15 && valid(&s) < 0.35, "{}", valid(&s));
    assert!(s.dense_fraction() < QaConfig::default().thresholds.min_dense_fraction);
    assert!(a.dense_fraction() >= QaConfig::default().thresholds.min_dense_fraction);
}

#[test]
fn sparse_pairs_are_tested_per_cell_and_not_compared_with_the_table() {
    let cfg = QaConfig::default();
    // A recorded overlap far from anything computed (a swapped / stale row).
    let wrong = Some(TableEntry { overlap_ab: 0.95, overlap_ba: 0.02 });
    let (da, db) = pair(0, 1, false, 1.0);
    let dense = check_pair(&da, &db, 384, wrong, &cfg).unwrap();
    assert!(dense.has(Flag::TableMismatch), "dense rows are compared: {}", dense.flag_names());
    assert_eq!(dense.table_overlap_ab, 0.95);
    let (sa, sb) = pair(0, 1, true, 1.0);
    let sparse = check_pair(&sa, &sb, 384, wrong, &cfg).unwrap();
    println!(
        "sparse clean pair: flags [{}], in-grid {:.3} / {:.3}, consistency {:.3}, {} \
         correspondences; dense: in-grid {:.3} / {:.3}",
        sparse.flag_names(),
        sparse.in_grid_ab,
        sparse.in_grid_ba,
        sparse.depth_consistency,
        sparse.valid_corr,
        dense.in_grid_ab,
        dense.in_grid_ba
    );
    assert!(!sparse.has(Flag::TableMismatch), "{}", sparse.flag_names());
    assert!(sparse.table_overlap_ab.is_nan() && sparse.table_overlap_ba.is_nan());
    // Per-cell testing: the covisible points are tested (a four-corner interpolation would
    // find almost none), the depth agrees, and nothing is flagged.
    assert!(!sparse.has(Flag::LowOverlap) && !sparse.has(Flag::InconsistentDepth));
    assert!(sparse.in_grid_ab > 0.1 && sparse.in_grid_ba > 0.1);
    assert!(sparse.depth_consistency > 0.9, "{}", sparse.depth_consistency);
    // Mixed pair (one sparse view): not compared either.
    let mixed = check_pair(&da, &sb, 384, wrong, &cfg).unwrap();
    assert!(!mixed.has(Flag::TableMismatch), "{}", mixed.flag_names());
    // A depth-scale fault on a sparse view is still caught.
    let (fa, fb) = pair(0, 1, true, 1.1);
    let bad = check_pair(&fa, &fb, 384, None, &cfg).unwrap();
    println!("sparse pair, view b depth x1.1: [{}]", bad.flag_names());
    assert!(bad.has(Flag::InconsistentDepth), "{}", bad.flag_names());
}
