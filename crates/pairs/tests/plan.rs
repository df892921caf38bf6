#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Epoch plans and the mixture grammar: determinism, rank slicing, tiling, buckets, rejection
//! of anything that is not the DUSt3R grammar.

use std::collections::BTreeSet;

use geloc_core::Bucket;
use geloc_pairs::plan::{
    parse_dust3r, Catalog, EpochPlan, MixNode, Mixture, PlanItem, ResumeState, SourcePairs,
};
use geloc_pairs::PairsError;

fn manifest() -> Mixture {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../manifests/geloc3r.toml");
    Mixture::from_toml(&std::fs::read_to_string(path).unwrap(), path).unwrap()
}

/// A catalog with deterministic, varied masks: pair i of source d serves the buckets from
/// index `(i * 7 + d) % 5` down (suffix sets, as `fits_in` produces).
fn catalog(m: &Mixture, rows: usize) -> Catalog {
    let mut c = Catalog::new();
    for (d, s) in m.root.sources().iter().enumerate() {
        let masks = (0..rows).map(|i| 0x1fu8 << ((i * 7 + d) % 5) & 0x1f).collect();
        c.insert(
            (s.dataset.clone(), s.split.clone()),
            SourcePairs { masks, fingerprint: d as u64 },
        );
    }
    c
}

fn small_mix(n: u64) -> Mixture {
    let mut m = parse_dust3r(&format!(
        "{n} @ Co3d(split='train') + {n} @ MegaDepth(split='train') + 2 * Habitat(split='train')"
    ))
    .unwrap();
    m.seed = 5;
    m
}

fn all_items(p: &EpochPlan) -> Vec<PlanItem> {
    (0..p.steps()).flat_map(|s| p.batch(s).unwrap().items).collect()
}

#[test]
fn same_inputs_same_plan_and_epochs_differ() {
    let m = small_mix(300);
    let c = catalog(&m, 100);
    let a = EpochPlan::new(&m, &c, 3, 16).unwrap();
    let b = EpochPlan::new(&m, &c, 3, 16).unwrap();
    assert_eq!(a.hash(), b.hash());
    assert_eq!(all_items(&a), all_items(&b));
    let e4 = EpochPlan::new(&m, &c, 4, 16).unwrap();
    assert_eq!(e4.hash(), a.hash(), "the hash does not cover the epoch");
    assert_ne!(all_items(&e4), all_items(&a));
    let mut m2 = m.clone();
    m2.seed = 6;
    let s6 = EpochPlan::new(&m2, &c, 3, 16).unwrap();
    assert_ne!(s6.hash(), a.hash());
    assert_ne!(all_items(&s6), all_items(&a));
}

#[test]
fn rank_slices_disjoint_covering_equal_counts() {
    let m = small_mix(250);
    let c = catalog(&m, 90);
    let p = EpochPlan::new(&m, &c, 1, 24).unwrap();
    assert_eq!(p.total_draws(), 250 + 250 + 180);
    assert_eq!(p.steps(), 680 / 24);
    for world in [1u64, 2, 3, 4, 6, 8, 12, 24] {
        let mut positions = BTreeSet::new();
        for rank in 0..world {
            let mut steps = 0;
            for s in 0..p.steps() {
                let b = p.rank_batch(s, rank, world).unwrap();
                assert_eq!(b.items.len() as u64, 24 / world);
                for it in &b.items {
                    assert!(positions.insert(it.position), "position {} twice", it.position);
                }
                steps += 1;
            }
            assert_eq!(steps, p.steps());
        }
        let expected: BTreeSet<u64> = (0..p.steps() * 24).collect();
        assert_eq!(positions, expected, "world {world}");
    }
    assert!(p.rank_batch(0, 0, 5).is_err(), "5 does not divide 24");
    assert!(p.rank_batch(0, 4, 4).is_err());
    assert!(p.batch(p.steps()).is_err());
}

#[test]
fn world_8_is_world_2_regrouped() {
    let m = manifest();
    let c = catalog(&m, 3000);
    let p = EpochPlan::new(&m, &c, 7, 64).unwrap();
    for s in [0, 1, p.steps() / 2, p.steps() - 1] {
        for r2 in 0..2 {
            let two = p.rank_batch(s, r2, 2).unwrap();
            let eight: Vec<PlanItem> =
                (0..4).flat_map(|j| p.rank_batch(s, r2 * 4 + j, 8).unwrap().items).collect();
            assert_eq!(two.items, eight);
            assert_eq!(two.bucket, p.rank_batch(s, r2 * 4, 8).unwrap().bucket);
        }
    }
}

#[test]
fn tiling_when_n_exceeds_available() {
    let m = parse_dust3r("1000 @ Co3d(split='train')").unwrap();
    let c = catalog(&m, 300);
    let p = EpochPlan::new(&m, &c, 0, 10).unwrap();
    let mut counts = vec![0u32; 300];
    for it in all_items(&p) {
        counts[it.pair as usize] += 1;
    }
    // 1000 draws of 300 pairs: every pair 3 or 4 times (exactly 100 pairs 4 times).
    assert!(counts.iter().all(|&n| n == 3 || n == 4), "{counts:?}");
    assert_eq!(counts.iter().filter(|&&n| n == 4).count(), 100);
    // N < available: no repeats, a different subset each epoch.
    let m = parse_dust3r("100 @ Co3d(split='train')").unwrap();
    let subset = |e| {
        let p = EpochPlan::new(&m, &c, e, 10).unwrap();
        let s: BTreeSet<u64> = all_items(&p).iter().map(|i| i.pair).collect();
        assert_eq!(s.len(), 100);
        s
    };
    assert_ne!(subset(0), subset(1));
}

#[test]
fn repeat_operator_repeats_in_a_row() {
    let m = parse_dust3r("3 * Co3d(split='train')").unwrap();
    let c = catalog(&m, 10);
    let p = EpochPlan::new(&m, &c, 0, 30).unwrap();
    let mut counts = [0u32; 10];
    for it in all_items(&p) {
        counts[it.pair as usize] += 1;
    }
    assert_eq!(counts, [3; 10]);
}

#[test]
fn every_batch_bucket_is_served_by_all_its_pairs() {
    let m = manifest();
    let c = catalog(&m, 2000);
    let p = EpochPlan::new(&m, &c, 2, 32).unwrap();
    let sources = p.sources();
    let mut used = BTreeSet::new();
    for s in 0..p.steps() {
        let b = p.batch(s).unwrap();
        used.insert(b.bucket);
        let bit = geloc_pairs::plan::bucket_bit(b.bucket);
        for it in &b.items {
            let (d, sp) = sources[it.source];
            let mask = c[&(d.to_string(), sp.to_string())].masks[it.pair as usize];
            assert!(mask & bit != 0, "step {s}: pair {it:?} does not serve {}", b.bucket);
        }
    }
    // With suffix masks the common set is the smallest bucket or more: 512x160 always.
    assert!(used.contains(&Bucket::L512x160));
}

#[test]
fn disjoint_masks_are_substituted_within_the_source() {
    // Source rows alternate between serving only 512x384 and only 512x160.
    let m = parse_dust3r("64 @ Co3d(split='train')").unwrap();
    let mut c = Catalog::new();
    let masks = (0..64).map(|i| if i % 2 == 0 { 0b00001 } else { 0b10000 }).collect();
    c.insert(("co3d".into(), "train".into()), SourcePairs { masks, fingerprint: 1 });
    let p = EpochPlan::new(&m, &c, 0, 16).unwrap();
    for s in 0..p.steps() {
        let b = p.batch(s).unwrap();
        let bit = geloc_pairs::plan::bucket_bit(b.bucket);
        let masks = &c[&("co3d".to_string(), "train".to_string())].masks;
        assert!(b.items.iter().all(|it| masks[it.pair as usize] & bit != 0));
        assert!(b.substituted > 0);
    }
}

#[test]
fn resume_state_round_trip() {
    let m = small_mix(100);
    let c = catalog(&m, 50);
    let p = EpochPlan::new(&m, &c, 9, 8).unwrap();
    let st = p.resume_state(5);
    assert_eq!(st, ResumeState { plan_hash: p.hash(), epoch: 9, step: 5 });
    p.check_resume(&st).unwrap();
    let other = EpochPlan::new(&m, &c, 8, 8).unwrap();
    assert!(other.check_resume(&st).is_err());
    let mut c2 = c.clone();
    c2.get_mut(&("co3d".to_string(), "train".to_string())).unwrap().fingerprint = 99;
    let changed = EpochPlan::new(&m, &c2, 9, 8).unwrap();
    assert_ne!(changed.hash(), p.hash(), "table fingerprint is part of the hash");
}

#[test]
fn manifest_is_the_paper_mix() {
    let m = manifest();
    assert_eq!(m.buckets, Bucket::LANDSCAPE.to_vec());
    let MixNode::Cat(items) = &m.root else { panic!("not a concatenation") };
    assert_eq!(items.len(), 10);
    let names: BTreeSet<&str> = m.root.sources().iter().map(|s| s.dataset.as_str()).collect();
    assert_eq!(names.len(), 10);
    for it in items {
        assert!(matches!(it, MixNode::Resized { n: 50_000, .. }), "{it:?}");
    }
    let c = catalog(&m, 20_000);
    let p = EpochPlan::new(&m, &c, 0, 256).unwrap();
    assert_eq!(p.total_draws(), 500_000);
    assert_eq!(p.steps(), 500_000 / 256);
    assert!(p.summary().iter().all(|s| s.draws == 50_000));
}

#[test]
fn grammar_accepts_dust3r_strings() {
    let s = "10_000 @ Habitat(1_000_000, split='train', ROOT='data/habitat_processed', \
             aug_crop=16, resolution=[(512, 384), (512, 336), (512, 288), (512, 256), (512, 160)], \
             transform=ColorJitter) + 10_000 @ BlendedMVS(split='train', mask_sky=True, \
             resolution=[(512, 384), (512, 336), (512, 288), (512, 256), (512, 160)], seed=-1.5e-3)";
    let m = parse_dust3r(s).unwrap();
    assert_eq!(m.buckets.len(), 5);
    let src = m.root.sources();
    assert_eq!(src[0].dataset, "habitat");
    assert_eq!(src[0].split, "train");
    assert_eq!(src[0].params["_0"], "1000000");
    assert_eq!(src[0].params["transform"], "ColorJitter");
    assert_eq!(src[1].params["seed"], "-0.0015");
    // Python precedence: 2 * 3 @ x is 6 @ x; parentheses nest.
    let m = parse_dust3r("2 * 3 @ Co3d(split='train') + 4 * (10 @ Waymo() + MegaDepth())").unwrap();
    assert_eq!(
        m.root.canonical(),
        "6 @ co3d(split='train') + 4 * (10 @ waymo(split='all') + megadepth(split='all'))"
    );
    let m = parse_dust3r("50_000 @ MegaDepth(split='train', resolution=[(256, 256)])");
    assert!(m.is_err(), "256x256 is not a geloc bucket");
}

#[test]
fn grammar_rejects_everything_else() {
    let bad = [
        "__import__('os')",
        "__import__('os').system('rm -rf /')",
        "10 @ Co3d(split=__import__('os'))",
        "10 @ Co3d(split='train').__class__",
        "10 @ Co3d(split=open('x'))",
        "10 @ Co3d(**kw)",
        "lambda: 0",
        "10 @ 5 * Co3d()",
        "10 @ Co3d() * 2",
        "10 @ Co3d(); 1",
        "10 @ Co3d(split='a' 'b')",
        "10 @ Co3d(split=\"x\\n\")",
        "10 @ Co3d(x=1, 2)",
        "10 @ Co3d(split='train'",
        "1__0 @ Co3d()",
        "10 @ Co3d(split=f'x')",
        "10 @ Co3d(x=[1, 2)",
        "10 @ Co3d(resolution=[(512, 384)]) + 10 @ Waymo(resolution=[(512, 160)])",
        "exec('print(1)')",
        "",
        "10 @ Co3d(split='train', split='test')",
        "10 @ Co3d(x=1 if True else 2)",
    ];
    for s in bad {
        match parse_dust3r(s) {
            Err(PairsError::Grammar { expected, found, line, column, .. }) => {
                assert!(
                    !expected.is_empty() && !found.is_empty() && line >= 1 && column >= 1,
                    "{s}"
                );
            }
            other => panic!("{s:?} was not rejected with a grammar error: {other:?}"),
        }
    }
    let e = parse_dust3r("__import__('os')").unwrap_err().to_string();
    assert!(e.contains("column 1") && e.contains("dataset class"), "{e}");
    let e = parse_dust3r("10 @ Co3d(split='train').x").unwrap_err().to_string();
    assert!(e.contains("column 25") && e.contains("found `.`"), "{e}");
}

#[test]
fn missing_tables_and_empty_sources_are_errors() {
    let m = small_mix(10);
    assert!(matches!(EpochPlan::new(&m, &Catalog::new(), 0, 4), Err(PairsError::Plan(_))));
    let mut c = catalog(&m, 10);
    c.insert(("co3d".into(), "train".into()), SourcePairs { masks: vec![0; 5], fingerprint: 0 });
    let e = EpochPlan::new(&m, &c, 0, 4).unwrap_err().to_string();
    assert!(e.contains("no usable pairs"), "{e}");
}
