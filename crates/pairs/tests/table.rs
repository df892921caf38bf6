#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Pair tables: mined rows round-trip through parquet, the bytes do not depend on row order,
//! and a plan can be built from the tables.

use geloc_pairs::mine::{mine_scene, MineConfig};
use geloc_pairs::plan::{parse_dust3r, EpochPlan};
use geloc_pairs::table::{catalog_from_rows, read_table, rows_from_mined, write_table, PairRow};
use geloc_pairs::views::{InMemoryScene, MemoryView, ViewMeta};
use geloc_synth::{Rig, Scene, SceneSpec};

fn rows(seed: u64) -> Vec<PairRow> {
    let s = Scene::generate(&SceneSpec::new(Rig::Drive, 60, 64, 48, seed)).unwrap();
    let views = s
        .render_all()
        .unwrap()
        .into_iter()
        .map(|f| MemoryView {
            meta: ViewMeta {
                id: format!("v{:04}", f.index),
                k: f.intrinsics,
                world_from_cam: f.world_from_cam,
                width: f.width,
                height: f.height,
            },
            depth: Some(f.depth),
        })
        .collect();
    let scene = InMemoryScene { dataset: "waymo".into(), scene: format!("seg{seed}"), views };
    let (pairs, _) = mine_scene(&scene, &MineConfig::default()).unwrap();
    assert!(!pairs.is_empty());
    rows_from_mined(&scene, "train", &pairs).unwrap()
}

fn same(a: &PairRow, b: &PairRow) -> bool {
    let f = |x: f64, y: f64| x == y || (x.is_nan() && y.is_nan());
    (
        &a.dataset, &a.split, &a.scene, &a.view_a, &a.view_b, a.corr_ab, a.corr_ba, a.buckets,
        &a.source,
    ) == (
        &b.dataset, &b.split, &b.scene, &b.view_a, &b.view_b, b.corr_ab, b.corr_ba, b.buckets,
        &b.source,
    ) && f(a.overlap_ab, b.overlap_ab)
        && f(a.overlap_ba, b.overlap_ba)
        && f(a.rotation_deg, b.rotation_deg)
        && f(a.baseline, b.baseline)
        && f(a.score, b.score)
}

#[test]
fn round_trip_sorted_and_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let mut all: Vec<PairRow> = rows(2).into_iter().chain(rows(1)).collect();
    let mut reversed: Vec<PairRow> = all.iter().rev().cloned().collect();
    let (p1, p2) = (dir.path().join("a.parquet"), dir.path().join("b.parquet"));
    write_table(&p1, &mut all).unwrap();
    write_table(&p2, &mut reversed).unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    let back = read_table(&p1).unwrap();
    assert_eq!(back.len(), all.len());
    assert!(back.iter().zip(&all).all(|(a, b)| same(a, b)));
    let keys: Vec<_> = back.iter().map(|r| (&r.scene, &r.view_a, &r.view_b)).collect();
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(keys, sorted);
    assert!(back.iter().all(|r| r.view_a < r.view_b && r.source == "mined"));
    assert!(back.iter().all(|r| r.overlap_ab >= 0.1 && r.overlap_ba <= 0.9));
}

#[test]
fn plan_over_tables() {
    let r = rows(3);
    let cat = catalog_from_rows(&r);
    assert_eq!(cat[&("waymo".to_string(), "train".to_string())].masks.len(), r.len());
    let mut m = parse_dust3r("500 @ Waymo(split='train')").unwrap();
    m.seed = 1;
    // 64x48 views serve no 512 bucket, so no pair is usable.
    let e = EpochPlan::new(&m, &cat, 0, 10).unwrap_err().to_string();
    assert!(e.contains("no usable pairs"), "{e}");
    let mut r2 = r.clone();
    for x in &mut r2 {
        x.buckets = 0b11111;
    }
    let p = EpochPlan::new(&m, &catalog_from_rows(&r2), 0, 10).unwrap();
    assert_eq!(p.steps(), 50);
}

#[test]
fn corrupt_or_foreign_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.parquet");
    std::fs::write(&p, b"PAR1 not really").unwrap();
    let e = read_table(&p).unwrap_err().to_string();
    assert!(e.contains("x.parquet"), "{e}");
    let mut rr = rows(4);
    write_table(&p, &mut rr).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    assert!(read_table(&p).is_err());
}
