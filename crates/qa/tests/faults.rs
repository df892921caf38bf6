#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Fault injection: each convention error, applied to otherwise-correct synthetic data, is
//! flagged with the right reason; the clean data raises no flag at all.

use geloc_qa::check::TableEntry;
use geloc_qa::synthetic::{synth_set, Fault, SynthSet};
use geloc_qa::{check_pair, Flag, PairCheck, QaConfig};
use geloc_synth::Rig;

const FRAMES: usize = 8;

fn set(fault: Fault) -> SynthSet {
    synth_set("orbitset", "scene0", Rig::Orbit, FRAMES, 256, 192, 7, true, fault).unwrap()
}

fn run(s: &SynthSet) -> Vec<PairCheck> {
    run_with(s, &QaConfig::default())
}

fn run_with(s: &SynthSet, cfg: &QaConfig) -> Vec<PairCheck> {
    s.chain(1)
        .into_iter()
        .map(|(i, j)| check_pair(&s.views[i], &s.views[j], 192, None, cfg).unwrap())
        .collect()
}

fn summary(c: &[PairCheck]) -> String {
    c.iter()
        .map(|c| {
            format!(
                "{}->{} [{}] cons={:.3} med={:.2e} in={:.2}/{:.2} corr={} rot={:.3}\n",
                c.view_a,
                c.view_b,
                c.flag_names(),
                c.depth_consistency,
                c.median_rel_depth_err,
                c.in_grid_ab,
                c.in_grid_ba,
                c.valid_corr,
                c.recovery.robust_rot_err_deg
            )
        })
        .collect()
}

fn all_have(c: &[PairCheck], f: Flag) {
    for p in c {
        assert!(p.has(f), "{} missing on {} -> {}:\n{}", f.name(), p.view_a, p.view_b, summary(c));
    }
}

#[test]
fn clean_data_raises_no_flag() {
    let s = set(Fault::None);
    for cfg in [QaConfig::default(), QaConfig::exact_depth()] {
        let c = run_with(&s, &cfg);
        eprintln!("clean:\n{}", summary(&c));
        for p in &c {
            assert_eq!(p.flags, 0, "clean pair flagged:\n{}", summary(&c));
            assert!(p.gcr_applies);
            assert!(p.median_rel_depth_err < 1e-6);
            assert!(p.recovery.robust_solved && p.recovery.paper_solved);
            assert!(p.recovery.robust_rot_err_deg < 1.0);
        }
    }
}

#[test]
fn world_to_camera_poses_are_inconsistent() {
    let c = run(&set(Fault::WorldToCamera));
    eprintln!("{}", summary(&c));
    all_have(&c, Flag::InconsistentDepth);
}

#[test]
fn millimetre_depth_is_out_of_range_and_inconsistent() {
    let c = run(&set(Fault::DepthMillimetres));
    eprintln!("{}", summary(&c));
    all_have(&c, Flag::DepthRange);
    all_have(&c, Flag::InconsistentDepth);
}

#[test]
fn intrinsics_of_the_wrong_resolution_are_flagged() {
    let c = run(&set(Fault::WrongResolutionK));
    eprintln!("{}", summary(&c));
    all_have(&c, Flag::BadIntrinsics);
    all_have(&c, Flag::InconsistentDepth);
}

#[test]
fn principal_point_10px_off_is_inconsistent() {
    let c = run(&set(Fault::PrincipalOffset(10.0)));
    eprintln!("pp10:\n{}", summary(&c));
    all_have(&c, Flag::InconsistentDepth);
}

#[test]
fn principal_point_half_pixel_off_is_found_with_exact_depth() {
    // Invisible to the depth test at 5 % (and to the default 1 % median threshold meant for
    // real, noisy depth): it shows as a median relative depth error of ~1e-3 against ~3e-8.
    let s = set(Fault::PrincipalOffset(0.5));
    let c = run_with(&s, &QaConfig::exact_depth());
    eprintln!("{}", summary(&c));
    all_have(&c, Flag::InconsistentDepth);
}

#[test]
fn one_corrupted_depth_map_flags_exactly_its_pairs() {
    let bad = 3;
    let s = set(Fault::CorruptDepth(bad));
    let c = run(&s);
    eprintln!("{}", summary(&c));
    let key = &s.views[bad].key;
    for p in &c {
        let touches = &p.view_a == key || &p.view_b == key;
        assert_eq!(p.has(Flag::InconsistentDepth), touches, "{}", summary(&c));
        if !touches {
            assert_eq!(p.flags, 0);
        }
    }
}

#[test]
fn depth_from_the_next_frame_is_inconsistent() {
    let c = run_with(&set(Fault::DepthOffByOne), &QaConfig::exact_depth());
    eprintln!("off-by-one:\n{}", summary(&c));
    // The last frame keeps its own depth, so pair (6, 7) carries depth of frames (7, 7).
    all_have(&c, Flag::InconsistentDepth);
}

#[test]
fn swapped_views_in_a_pair_table_are_flagged() {
    // Walking forward makes the overlaps asymmetric (the later view sees a part of the
    // earlier one: 0.2-0.45 one way, 0.55-0.8 the other), so a row whose views are swapped
    // carries the wrong overlaps.
    let s = synth_set("walk", "s0", Rig::Walk, 6, 256, 192, 7, true, Fault::None).unwrap();
    let cfg = QaConfig::default();
    let mut asymmetric = 0;
    for step in 1..=2 {
        for (i, j) in s.chain(step) {
            let row = check_pair(&s.views[i], &s.views[j], 192, None, &cfg).unwrap();
            // The table recorded (a, b) with the miner's overlaps; a second row lists the
            // same pair with its views swapped but the overlaps kept.
            let table =
                TableEntry { overlap_ab: row.corr_overlap_ab, overlap_ba: row.corr_overlap_ba };
            let same = check_pair(&s.views[i], &s.views[j], 192, Some(table), &cfg).unwrap();
            let swapped = check_pair(&s.views[j], &s.views[i], 192, Some(table), &cfg).unwrap();
            assert!(!same.has(Flag::TableMismatch), "{}", summary(std::slice::from_ref(&same)));
            assert_eq!(same.flags, row.flags, "the table entry changed other flags");
            let diff = (row.corr_overlap_ab - row.corr_overlap_ba).abs();
            eprintln!(
                "{i}->{j}: overlaps {:.3} / {:.3}, swapped flagged: {}",
                row.corr_overlap_ab,
                row.corr_overlap_ba,
                swapped.has(Flag::TableMismatch)
            );
            if diff > cfg.thresholds.max_table_overlap_diff {
                asymmetric += 1;
                assert!(swapped.has(Flag::TableMismatch));
                assert_eq!(swapped.table_overlap_ab, row.corr_overlap_ab);
            } else {
                assert!(!swapped.has(Flag::TableMismatch));
            }
        }
    }
    eprintln!("asymmetric pairs: {asymmetric}");
    assert!(asymmetric > 0, "no pair with asymmetric overlap: the test would not test anything");
}
