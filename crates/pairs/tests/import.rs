#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Pair-file import against fixtures written by numpy at test time, in each upstream layout
//! (python from $GELOC_VENV, default ~/.cache/geloc/venv, created by scripts/py_env.sh when
//! missing).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use geloc_ingest::Limits;
use geloc_pairs::import::{
    read_pair_file, resolve_pairs, MapResolver, PairFileKind, ResolvedView, UpstreamRef,
};
use geloc_pairs::table::{read_table, write_table};

fn python() -> PathBuf {
    // The tests of this file run in parallel: one of them creates the venv, the others wait.
    static VENV: Mutex<()> = Mutex::new(());
    let _guard = VENV.lock().unwrap_or_else(|e| e.into_inner());
    let venv = std::env::var_os("GELOC_VENV").map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(std::env::var_os("HOME").unwrap()).join(".cache/geloc/venv")
    });
    let py = venv.join("bin/python");
    if !py.exists() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        let ok = Command::new("bash").arg("scripts/py_env.sh").current_dir(root).status().unwrap();
        assert!(ok.success(), "scripts/py_env.sh failed");
    }
    py
}

const WRITER: &str = r#"
import sys, numpy as np
d = sys.argv[1]
# ScanNet++ selected_pairs.npz (one scene); DSC00002 is referenced but 'removed upstream'.
np.savez(f"{d}/selected_pairs.npz", selection=np.array(["DSC00000", "DSC00001", "DSC00002", "frame_000010"]),
         pairs=np.array([[0, 1, 7], [1, 3, 7], [2, 3, 9]], dtype=np.int64))
# all_metadata.npz (ScanNet++ / ARKitScenes processed).
np.savez(f"{d}/all_metadata.npz", counts=np.array([0, 2]), scenes=np.array(["sceneA", "sceneB"]),
         sceneids=np.array([0, 0, 1, 1, 1]), images=np.array(["a0", "a1", "b0", "b1", "b2"]),
         intrinsics=np.zeros((5, 3, 3), np.float32), trajectories=np.zeros((5, 4, 4), np.float32),
         pairs=np.array([[0, 1, 0], [2, 4, 1], [3, 4, 2]], dtype=np.int32))
# megadepth_pairs.npz with a structured pairs array.
mega = np.zeros(3, dtype=[("scene_id", "<i4"), ("im1_id", "<i4"), ("im2_id", "<i4"), ("score", "<f4")])
mega["scene_id"] = [0, 1, 1]; mega["im1_id"] = [0, 1, 2]; mega["im2_id"] = [1, 2, 0]; mega["score"] = [0.5, 0.25, 2.0]
np.savez(f"{d}/megadepth_pairs.npz", scenes=np.array(["0001 0", "0015 1"]),
         images=np.array(["x.jpg", "y.jpg", "z.jpg"]), pairs=mega)
# blendedmvs_pairs.npy.
b = np.zeros(2, dtype=[("seq_high", "<u4"), ("seq_low", "<u8"), ("img1", "<u2"), ("img2", "<u2"), ("score", "<f4")])
b["seq_high"] = [0x5a3cd9b4, 1]; b["seq_low"] = [np.uint64(0x123456789abcdef0), 2]; b["img1"] = [3, 4]; b["img2"] = [12, 5]
b["score"] = [100.5, 7.0]
np.save(f"{d}/blendedmvs_pairs.npy", b)
# staticthings_pairs.npy.
s = np.zeros(2, dtype=[("scene", "S1"), ("seq", "<i8"), ("cam1", "S1"), ("im1", "<i8"), ("cam2", "S1"), ("im2", "<i8")])
s["scene"] = [b"A", b"C"]; s["seq"] = [7, 123]; s["cam1"] = [b"l", b"r"]; s["im1"] = [6, 15]; s["cam2"] = [b"r", b"r"]; s["im2"] = [6, 9]
np.save(f"{d}/staticthings_pairs.npy", s)
np.save(f"{d}/staticthings_badcam.npy", np.array([(b"A", 1, b"x", 6, b"l", 7)], dtype=s.dtype))
# waymo_pairs.npz.
np.savez(f"{d}/waymo_pairs.npz", scenes=np.array(["segment-1.tfrecord", "segment-2.tfrecord"]),
         frames=np.array(["00000_1", "00001_1", "00001_2"]), pairs=np.array([[0, 0, 1], [1, 1, 2]]))
# ReLoc3R RealEstate10K train_metadata_pairs.npz.
np.savez(f"{d}/train_metadata_pairs.npz", img_pairs=np.array([["0a1b/000.png", "0a1b/030.png"], ["ffee/010.png", "ffee/011.png"]]),
         camera_params=np.zeros((2, 2, 3, 3)), w2c=np.zeros((2, 2, 4, 4)))
# Out-of-range index.
np.savez(f"{d}/bad_index.npz", selection=np.array(["a"]), pairs=np.array([[0, 5]]))
"#;

fn fixtures() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let st = Command::new(python()).arg("-c").arg(WRITER).arg(dir.path()).status().unwrap();
    assert!(st.success(), "numpy fixture writer failed");
    dir
}

fn refs(dir: &Path, file: &str, kind: PairFileKind) -> Vec<(String, String, String, String, f64)> {
    read_pair_file(&dir.join(file), &kind, &Limits::default())
        .unwrap()
        .into_iter()
        .map(|p| (p.a.scene, p.a.name, p.b.scene, p.b.name, p.score))
        .collect()
}

fn r(s: &str, a: &str, t: &str, b: &str) -> (String, String, String, String) {
    (s.into(), a.into(), t.into(), b.into())
}

fn no_score(
    v: Vec<(String, String, String, String, f64)>,
) -> Vec<(String, String, String, String)> {
    v.into_iter()
        .map(|x| {
            assert!(x.4.is_nan());
            (x.0, x.1, x.2, x.3)
        })
        .collect()
}

#[test]
fn every_upstream_layout() {
    let d = fixtures();
    let p = d.path();
    let sel = PairFileKind::SelectedPairs { scene: "036bce3393".into() };
    assert_eq!(
        no_score(refs(p, "selected_pairs.npz", sel)),
        vec![
            r("036bce3393", "DSC00000", "036bce3393", "DSC00001"),
            r("036bce3393", "DSC00001", "036bce3393", "frame_000010"),
            r("036bce3393", "DSC00002", "036bce3393", "frame_000010"),
        ]
    );
    assert_eq!(
        no_score(refs(p, "all_metadata.npz", PairFileKind::AllMetadata)),
        vec![
            r("sceneA", "a0", "sceneA", "a1"),
            r("sceneB", "b0", "sceneB", "b2"),
            r("sceneB", "b1", "sceneB", "b2")
        ]
    );
    let mega = refs(p, "megadepth_pairs.npz", PairFileKind::MegaDepth);
    let names: Vec<_> =
        mega.iter().map(|x| (x.0.as_str(), x.1.as_str(), x.3.as_str(), x.4)).collect();
    assert_eq!(
        names,
        vec![
            ("0001 0", "x.jpg", "y.jpg", 0.5),
            ("0015 1", "y.jpg", "z.jpg", 0.25),
            ("0015 1", "z.jpg", "x.jpg", 2.0)
        ]
    );
    let b = refs(p, "blendedmvs_pairs.npy", PairFileKind::BlendedMvs);
    assert_eq!(
        (b[0].0.as_str(), b[0].1.as_str(), b[0].3.as_str(), b[0].4),
        ("5a3cd9b4123456789abcdef0", "00000003", "00000012", 100.5)
    );
    assert_eq!(b[1].0, "000000010000000000000002");
    assert_eq!(
        no_score(refs(p, "staticthings_pairs.npy", PairFileKind::StaticThings3D)),
        vec![
            r("TRAIN/A/0007", "left/0006", "TRAIN/A/0007", "right/0006"),
            r("TRAIN/C/0123", "right/0015", "TRAIN/C/0123", "right/0009")
        ]
    );
    assert_eq!(
        no_score(refs(p, "waymo_pairs.npz", PairFileKind::Waymo)),
        vec![
            r("segment-1.tfrecord", "00000_1", "segment-1.tfrecord", "00001_1"),
            r("segment-2.tfrecord", "00001_1", "segment-2.tfrecord", "00001_2")
        ]
    );
    assert_eq!(
        no_score(refs(p, "train_metadata_pairs.npz", PairFileKind::RealEstate10K)),
        vec![r("0a1b", "000.png", "0a1b", "030.png"), r("ffee", "010.png", "ffee", "011.png")]
    );
}

#[test]
fn malformed_files_name_the_problem() {
    let d = fixtures();
    let l = Limits::default();
    let sel = PairFileKind::SelectedPairs { scene: "s".into() };
    let e = read_pair_file(&d.path().join("bad_index.npz"), &sel, &l).unwrap_err().to_string();
    assert!(e.contains("bad_index.npz") && e.contains("index 5 outside 0..1"), "{e}");
    let e = read_pair_file(
        &d.path().join("staticthings_badcam.npy"),
        &PairFileKind::StaticThings3D,
        &l,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("camera \"x\""), "{e}");
    // Wrong layout for the file: the missing key is named.
    let e = read_pair_file(&d.path().join("waymo_pairs.npz"), &PairFileKind::AllMetadata, &l)
        .unwrap_err()
        .to_string();
    assert!(e.contains("waymo_pairs.npz"), "{e}");
}

#[test]
fn resolution_counts_and_lists_unresolved_and_round_trips_a_table() {
    let d = fixtures();
    let sel = PairFileKind::SelectedPairs { scene: "036bce3393".into() };
    let pairs =
        read_pair_file(&d.path().join("selected_pairs.npz"), &sel, &Limits::default()).unwrap();
    let mut map = MapResolver::default();
    for (name, mask) in [("DSC00000", 0b11111u8), ("DSC00001", 0b11100), ("frame_000010", 0b10000)]
    {
        map.0.insert(
            UpstreamRef { scene: "036bce3393".into(), name: name.into() },
            ResolvedView {
                id: format!("scannetpp/036bce3393/{name}"),
                scene: "036bce3393".into(),
                buckets: mask,
            },
        );
    }
    let (mut rows, rep) = resolve_pairs("scannetpp", "train", &pairs, &map);
    assert_eq!((rep.total, rep.resolved, rep.unresolved_pairs), (3, 2, 1));
    assert_eq!(
        rep.unresolved_refs,
        vec![UpstreamRef { scene: "036bce3393".into(), name: "DSC00002".into() }]
    );
    assert_eq!(rows[0].buckets, 0b11100);
    assert_eq!(rows[1].buckets, 0b10000);
    assert!(rows.iter().all(|r| r.source == "imported"));
    let out = d.path().join("t.parquet");
    write_table(&out, &mut rows).unwrap();
    let back = read_table(&out).unwrap();
    assert_eq!(back.len(), 2);
    for (a, b) in rows.iter().zip(&back) {
        assert_eq!(
            (&a.view_a, &a.view_b, a.buckets, &a.scene),
            (&b.view_a, &b.view_b, b.buckets, &b.scene)
        );
        assert!(b.overlap_ab.is_nan() && b.score.is_nan());
    }
}
