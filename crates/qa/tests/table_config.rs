#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Parquet round trip of the checker's table, TOML config defaults and rejection, seeded
//! determinism, sampling, pair lists.

use geloc_qa::inputs::{parse_pair_list, sample};
use geloc_qa::synthetic::{synth_set, Fault};
use geloc_qa::table::{read_checks, write_checks};
use geloc_qa::{check_pair, QaConfig};
use geloc_synth::Rig;

#[test]
fn checks_round_trip_through_parquet_and_are_deterministic() {
    let s = synth_set("d", "s", Rig::Orbit, 4, 128, 96, 3, false, Fault::None).unwrap();
    let cfg = QaConfig::default();
    let run = || -> Vec<_> {
        s.chain(1)
            .into_iter()
            .map(|(i, j)| check_pair(&s.views[i], &s.views[j], 96, None, &cfg).unwrap())
            .collect()
    };
    let a = run();
    let b = run();
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    let dir = tempfile::tempdir().unwrap();
    let p1 = dir.path().join("a.parquet");
    let p2 = dir.path().join("b.parquet");
    write_checks(&p1, &a).unwrap();
    write_checks(&p2, &b).unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    let back = read_checks(&p1).unwrap();
    // Debug formatting compares NaN fields as equal.
    assert_eq!(format!("{back:?}"), format!("{a:?}"));
    // A different base seed changes the perturbation, not the geometry.
    let mut cfg2 = cfg;
    cfg2.perturbation.seed = 99;
    let c = check_pair(&s.views[0], &s.views[1], 96, None, &cfg2).unwrap();
    assert_ne!(c.recovery.seed, a[0].recovery.seed);
    assert_eq!(c.depth_consistency, a[0].depth_consistency);
}

#[test]
fn config_defaults_overrides_and_rejections() {
    assert_eq!(QaConfig::from_toml("", "t").unwrap(), QaConfig::default());
    let c = QaConfig::from_toml("[thresholds]\nmin_consistency = 0.5\n", "t").unwrap();
    assert_eq!(c.thresholds.min_consistency, 0.5);
    assert_eq!(c.thresholds.rel_tol, 0.05);
    let e = QaConfig::from_toml("[thresholds]\nmin_consistensy = 0.5\n", "t").unwrap_err();
    assert!(e.to_string().contains("min_consistensy"), "{e}");
    let e = QaConfig::from_toml("[perturbation]\noutlier_fraction = 1.5\n", "t").unwrap_err();
    assert!(e.to_string().contains("perturbation.outlier_fraction"), "{e}");
    let e = QaConfig::from_toml("[gates]\ntable_mismatch = -1.0\n", "t").unwrap_err();
    assert!(e.to_string().contains("gates.table_mismatch"), "{e}");
}

#[test]
fn sample_is_seeded_ordered_and_bounded() {
    let items: Vec<u32> = (0..100).collect();
    let a = sample(&items, 10, 5);
    assert_eq!(a, sample(&items, 10, 5));
    assert_ne!(a, sample(&items, 10, 6));
    assert_eq!(a.len(), 10);
    assert!(a.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(sample(&items, 1000, 5), items);
}

#[test]
fn pair_lists_parse_and_reject_bad_lines() {
    let p = parse_pair_list("# c\n\na/s/1 a/s/2\n  a/s/2\ta/s/3 \n", "f").unwrap();
    assert_eq!(p, vec![("a/s/1".into(), "a/s/2".into()), ("a/s/2".into(), "a/s/3".into())]);
    let e = parse_pair_list("a b c\n", "f").unwrap_err();
    assert!(e.to_string().contains("f line 1"), "{e}");
}

#[test]
fn the_documented_config_file_is_the_default() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../manifests/qa.toml");
    assert_eq!(QaConfig::from_file(&path).unwrap(), QaConfig::default());
}
