#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Covisibility mining on synthetic scenes from geloc-synth: pruned mining equals brute force
//! on the pairs it keeps, and loses < 1 % of the pairs with overlap >= 0.1 both ways.

use std::collections::BTreeMap;

use geloc_core::transform::cam2_from_cam1;
use geloc_corr3d2d::{overlap, DepthTestConfig, UnprojectConfig, View};
use geloc_pairs::mine::{mine_scene, Candidates, Keep, MineConfig, MinedPair};
use geloc_pairs::views::{InMemoryScene, MemoryView, ViewMeta};
use geloc_synth::{Rig, Scene, SceneSpec};

fn synth(rig: Rig, frames: usize, w: usize, h: usize, seed: u64) -> InMemoryScene {
    let scene = Scene::generate(&SceneSpec::new(rig, frames, w, h, seed)).unwrap();
    let views = scene
        .render_all()
        .unwrap()
        .into_iter()
        .map(|f| MemoryView {
            meta: ViewMeta {
                id: format!("f{:06}", f.index),
                k: f.intrinsics,
                world_from_cam: f.world_from_cam,
                width: f.width,
                height: f.height,
            },
            depth: Some(f.depth),
        })
        .collect();
    InMemoryScene { dataset: "synth".into(), scene: format!("{}-{seed}", rig.name()), views }
}

fn band(lo: f64, hi: f64, candidates: Candidates) -> MineConfig {
    MineConfig { candidates, keep: Keep::Band { lo, hi }, ..MineConfig::default() }
}

fn by_key(p: &[MinedPair]) -> BTreeMap<(usize, usize), MinedPair> {
    p.iter().map(|x| ((x.a, x.b), *x)).collect()
}

#[test]
fn pruned_equals_brute_force_and_loses_under_one_percent() {
    // (rig, frames, seed, whether the scene is sparse enough that pruning must skip most
    // pairs: trajectories are; a densely sampled room or orbit overlaps almost everywhere).
    let cases = [
        (Rig::Indoor, 240, 11, false),
        (Rig::Orbit, 200, 12, false),
        (Rig::Drive, 400, 13, true),
        (Rig::Scattered, 160, 14, false),
        (Rig::Walk, 300, 15, false),
    ];
    let (mut found, mut lost) = (0usize, 0usize);
    for (rig, frames, seed, sparse) in cases {
        let scene = synth(rig, frames, 64, 48, seed);
        let (brute, bs) = mine_scene(&scene, &band(0.1, 1.0, Candidates::All)).unwrap();
        let (pruned, ps) =
            mine_scene(&scene, &band(0.1, 1.0, MineConfig::default().candidates)).unwrap();
        assert_eq!(bs.candidates, frames * (frames - 1) / 2);
        if sparse {
            assert!(
                ps.scored * 2 < bs.scored,
                "{rig:?}: must prune ({} vs {})",
                ps.scored,
                bs.scored
            );
        }
        assert!(brute.len() > frames / 2, "{rig:?}: too few overlapping pairs ({})", brute.len());
        let b = by_key(&brute);
        for p in &pruned {
            let q = b.get(&(p.a, p.b)).unwrap_or_else(|| panic!("{rig:?}: pruned-only pair {p:?}"));
            assert_eq!(p, q);
        }
        let missing = brute.len() - pruned.len();
        eprintln!(
            "{rig:?}: brute {} pairs (scored {}), pruned {} (scored {}), lost {missing}",
            brute.len(),
            bs.scored,
            pruned.len(),
            ps.scored
        );
        found += brute.len();
        lost += missing;
        assert!(missing * 100 < brute.len(), "{rig:?}: lost {missing} of {}", brute.len());
    }
    assert!(lost * 100 < found, "lost {lost} of {found}");
}

#[test]
fn scores_match_corr3d2d_overlap_and_pose() {
    let scene = synth(Rig::Indoor, 40, 96, 72, 3);
    let (pairs, _) = mine_scene(&scene, &band(0.0, 1.0, Candidates::All)).unwrap();
    assert_eq!(pairs.len(), 40 * 39 / 2);
    for p in pairs.iter().step_by(37) {
        let (va, vb) = (&scene.views[p.a], &scene.views[p.b]);
        assert!(va.meta.id < vb.meta.id);
        let rel = cam2_from_cam1(&va.meta.world_from_cam, &vb.meta.world_from_cam);
        let o = overlap(
            View { depth: va.depth.as_ref().unwrap(), k: &va.meta.k },
            View { depth: vb.depth.as_ref().unwrap(), k: &vb.meta.k },
            &rel,
            &UnprojectConfig::default(),
            &DepthTestConfig::default(),
        )
        .unwrap();
        assert_eq!(p.overlap_ab, o.ratio_1to2);
        assert_eq!(p.overlap_ba, o.ratio_2to1);
        assert_eq!(p.corr_ab as usize, o.corr_1to2.num_valid());
        let ca = va.meta.world_from_cam.translation();
        let cb = vb.meta.world_from_cam.translation();
        assert!((p.baseline - (ca - cb).norm()).abs() < 1e-12);
        assert!((0.0..=180.0).contains(&p.rotation_deg));
        assert_eq!(p.buckets, 0, "64x48-class images serve no 512 bucket");
    }
}

#[test]
fn band_filters_both_directions() {
    let scene = synth(Rig::Orbit, 60, 64, 48, 4);
    let (all, _) = mine_scene(&scene, &band(0.0, 1.0, Candidates::All)).unwrap();
    let (kept, _) = mine_scene(&scene, &band(0.1, 0.9, Candidates::All)).unwrap();
    let expect: Vec<MinedPair> = all
        .into_iter()
        .filter(|p| [p.overlap_ab, p.overlap_ba].iter().all(|o| (0.1..=0.9).contains(o)))
        .collect();
    assert!(!expect.is_empty());
    assert_eq!(kept, expect);
}

#[test]
fn parity_rules() {
    let mut scene = synth(Rig::Orbit, 100, 32, 24, 5);
    let (co3d, st) = mine_scene(&scene, &MineConfig::co3d_parity()).unwrap();
    assert_eq!(co3d.len(), 495);
    assert_eq!(st.kept, 495);
    assert!(co3d.iter().all(|p| {
        let g = p.b - p.a;
        g % 5 == 0 && (5..=30).contains(&g)
    }));
    let (hab, _) = mine_scene(&scene, &MineConfig::habitat_parity()).unwrap();
    assert_eq!(hab.len(), 20 * 4);
    assert!(hab.iter().all(|p| p.a % 5 == 0 && p.b / 5 == p.a / 5));
    // Without depth: parity rules still pair (NaN overlaps), covisibility mining refuses.
    for v in &mut scene.views {
        v.depth = None;
    }
    let (nd, _) = mine_scene(&scene, &MineConfig::co3d_parity()).unwrap();
    assert_eq!(nd.len(), 495);
    assert!(nd.iter().all(|p| p.overlap_ab.is_nan() && p.corr_ab == 0));
    let e = mine_scene(&scene, &MineConfig::default()).unwrap_err().to_string();
    assert!(e.contains("no view has depth"), "{e}");
}

#[test]
fn views_without_depth_are_left_out_and_counted() {
    let mut scene = synth(Rig::Orbit, 24, 32, 24, 7);
    let cfg = MineConfig { candidates: Candidates::All, ..MineConfig::default() };
    let (full, st_full) = mine_scene(&scene, &cfg).unwrap();
    assert_eq!(st_full.without_depth, 0);
    let dropped = [3usize, 10, 17];
    for &i in &dropped {
        scene.views[i].depth = None;
    }
    let (part, st) = mine_scene(&scene, &cfg).unwrap();
    assert_eq!(st.views, 24);
    assert_eq!(st.without_depth, 3);
    // Exactly the full result without the pairs that touch a view without depth.
    let expect: Vec<_> = full
        .iter()
        .filter(|p| !dropped.contains(&p.a) && !dropped.contains(&p.b))
        .map(|p| (p.a, p.b, p.overlap_ab.to_bits(), p.overlap_ba.to_bits()))
        .collect();
    let got: Vec<_> =
        part.iter().map(|p| (p.a, p.b, p.overlap_ab.to_bits(), p.overlap_ba.to_bits())).collect();
    assert!(!expect.is_empty());
    assert_eq!(got, expect);
}

#[test]
fn same_output_on_any_thread_count() {
    let scene = synth(Rig::Indoor, 120, 64, 48, 6);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| mine_scene(&scene, &MineConfig::default()).unwrap())
    };
    let (a, sa) = run(1);
    let (b, sb) = run(3);
    assert_eq!(sa, sb);
    assert_eq!(a, b);
    let ids: Vec<(&str, &str)> = a
        .iter()
        .map(|p| (scene.views[p.a].meta.id.as_str(), scene.views[p.b].meta.id.as_str()))
        .collect();
    let mut sorted = ids.clone();
    sorted.sort();
    assert_eq!(ids, sorted);
}

#[test]
fn duplicate_ids_are_rejected() {
    let mut scene = synth(Rig::Orbit, 4, 32, 24, 7);
    scene.views[2].meta.id = scene.views[1].meta.id.clone();
    let e = mine_scene(&scene, &MineConfig::default()).unwrap_err().to_string();
    assert!(e.contains("duplicate view id"), "{e}");
}
