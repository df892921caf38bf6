#![allow(clippy::unwrap_used, clippy::expect_used)]
//! `.npy` / `.npz` readers against files written by numpy: the committed fixtures made by
//! tests/fixtures/make_fixtures.py, and the real LoFTR evaluation lists in
//! ../shared/data/real/loftr_eval_pairs.

use std::path::PathBuf;

use geloc_ingest::formats::npy::{read_npy, Dtype, ScalarKind};
use geloc_ingest::formats::npz::{read_npz, Npz};
use geloc_ingest::{ErrorKind, Limits};

fn fx(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/real/loftr_eval_pairs")
        .join(rel)
}

/// The generator's `base = arange(12).reshape(3, 4) * 0.5 - 1.0`.
fn base() -> Vec<f64> {
    (0..12).map(|i| f64::from(i) * 0.5 - 1.0).collect()
}

#[test]
fn scalar_dtypes_from_numpy() {
    let l = Limits::default();
    for f in ["f4.npy", "f8.npy", "f2.npy", "f4_v2.npy", "f8_big_endian.npy", "f8_fortran.npy"] {
        let a = read_npy(&fx(f), &l).unwrap();
        assert_eq!(a.shape, vec![3, 4], "{f}");
        assert_eq!(a.to_f64().unwrap(), base(), "{f}");
    }
    assert!(read_npy(&fx("f8_fortran.npy"), &l).unwrap().fortran_order);
    let ints = |f: &str| read_npy(&fx(f), &l).unwrap().to_i64().unwrap();
    assert_eq!(ints("u2.npy"), (0..12).map(|i| i * 5000).collect::<Vec<i64>>());
    assert_eq!(ints("i4.npy"), (0..12).map(|i| i - 6).collect::<Vec<i64>>());
    assert_eq!(ints("i8.npy"), (0..12).map(|i| i * -(1i64 << 40)).collect::<Vec<i64>>());
    assert_eq!(ints("u1.npy"), (0..12).map(|i| i * 20).collect::<Vec<i64>>());
    assert_eq!(ints("b1.npy"), (0..12).map(|i| i64::from(i % 3 == 0)).collect::<Vec<i64>>());
    let a = read_npy(&fx("i4_fortran_3d.npy"), &l).unwrap();
    assert_eq!(a.shape, vec![2, 3, 4]);
    assert_eq!(a.to_i64().unwrap(), (0..24).collect::<Vec<i64>>());
    // A float array is not silently truncated to integers.
    assert!(read_npy(&fx("f4.npy"), &l).unwrap().to_i64().is_err());
}

#[test]
fn structured_dtypes_from_numpy() {
    let l = Limits::default();
    let a = read_npy(&fx("structured_v3.npy"), &l).unwrap();
    assert_eq!(a.field_i64("prof\u{e4}").unwrap(), vec![1, 2, 3]);
    assert_eq!(a.field_f64("w").unwrap(), vec![0.25, 0.5, 0.75]);

    let b = read_npy(&fx("blendedmvs_pairs_like.npy"), &l).unwrap();
    assert_eq!(b.dtype.itemsize(), 4 + 8 + 2 + 2 + 4);
    assert_eq!(
        b.field_i64("seq_high").unwrap(),
        (0..5).map(|i| 0x5A00_0000 + i).collect::<Vec<_>>()
    );
    assert_eq!(
        b.field_i64("seq_low").unwrap(),
        (0..5).map(|i| 0x1234_5678_9ABC_DEF0 + i).collect::<Vec<_>>()
    );
    assert_eq!(b.field_i64("img2").unwrap(), vec![10, 11, 12, 13, 14]);
    assert_eq!(
        b.field_f64("score").unwrap(),
        (0..5).map(|i| f64::from(i) * 100.5).collect::<Vec<_>>()
    );

    let s = read_npy(&fx("staticthings_pairs_like.npy"), &l).unwrap();
    let Dtype::Structured(fields) = &s.dtype else { panic!("structured") };
    assert_eq!(fields[0].dtype.kind, ScalarKind::Bytes);
    assert_eq!(s.field_strings("scene").unwrap(), vec!["A", "B", "C", "A", "B"]);
    assert_eq!(s.field_strings("cam2").unwrap(), vec!["r", "r", "l", "l", "r"]);
    assert_eq!(s.field_i64("im2").unwrap(), vec![15, 14, 13, 12, 11]);
}

#[test]
fn npz_stored_and_deflate() {
    let l = Limits::default();
    for f in ["stored.npz", "deflate.npz"] {
        let arrays = read_npz(&fx(f), &l).unwrap();
        let keys: Vec<&str> = arrays.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, vec!["K", "depth", "maximum_depth", "names"], "{f}");
        assert_eq!(arrays[1].1.to_f64().unwrap(), base());
        assert_eq!(arrays[0].1.to_f64().unwrap()[..3], [500.0, 0.0, 320.0]);
        assert!(arrays[2].1.shape.is_empty());
        assert_eq!(arrays[2].1.to_f64().unwrap(), vec![7.5]);
        assert_eq!(arrays[3].1.to_strings().unwrap(), vec!["frame000001", "frame02"]);
    }
    let mut z = Npz::open(&fx("megadepth_pairs_like.npz"), &l).unwrap();
    assert_eq!(
        z.array("scenes").unwrap().to_strings().unwrap(),
        vec!["0001 0", "0015 1", "0022 0"]
    );
    let pairs = z.array("pairs").unwrap();
    assert_eq!(pairs.field_i64("scene_id").unwrap(), vec![0, 0, 1, 1, 2]);
    assert_eq!(pairs.field_i64("im2_id").unwrap(), vec![1, 4, 7, 10, 13]);
    assert_eq!(pairs.field_f64("score").unwrap(), vec![0.0, 0.125, 0.25, 0.375, 0.5]);
    let e = z.array("missing").unwrap_err();
    assert!(e.to_string().contains("missing.npy") && e.to_string().contains("pairs"), "{e}");
}

#[test]
fn real_loftr_scannet_lists() {
    let l = Limits::default();
    let mut z = Npz::open(&real("scannet_test_1500/test.npz"), &l).unwrap();
    let name = z.array("name").unwrap();
    assert_eq!(name.shape, vec![1500, 4]);
    let ids = name.to_i64().unwrap();
    // README / datasets.md: first row [707, 0, 15, 585].
    assert_eq!(&ids[..4], &[707, 0, 15, 585]);
    let rel = z.array("rel_pose").unwrap();
    assert_eq!(rel.shape, vec![1500, 12]);
    let v = rel.to_f64().unwrap();
    // Every rotation block is orthonormal (float32 storage).
    for row in v.chunks_exact(12) {
        for a in 0..3 {
            for b in 0..3 {
                let dot: f64 = (0..3).map(|k| row[4 * a + k] * row[4 * b + k]).sum();
                assert!((dot - f64::from(u8::from(a == b))).abs() < 1e-4, "{row:?}");
            }
        }
    }
    let intr = read_npz(&real("scannet_test_1500/intrinsics.npz"), &l).unwrap();
    assert_eq!(intr.len(), 100);
    for (k, a) in &intr {
        assert!(k.starts_with("scene") && k.ends_with("_00"), "{k}");
        let m = a.to_f64().unwrap();
        assert_eq!(a.shape, vec![3, 3]);
        assert!(
            m[0] > 500.0 && m[0] < 600.0 && (m[2] - 320.0).abs() < 5.0 && m[8] == 1.0,
            "{k}: {m:?}"
        );
    }
}

#[test]
fn real_loftr_megadepth_pickles_are_refused_cleanly() {
    let p = real("megadepth_test_1500_scene_info/0015_0.1_0.3.npz");
    let e = Npz::open(&p, &Limits::default()).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::BadMagic { .. }), "{e}");
    assert!(e.to_string().contains("0015_0.1_0.3.npz"));
}

#[test]
fn corrupt_npz() {
    let dir = tempfile::tempdir().unwrap();
    let l = Limits::default();
    let bytes = std::fs::read(fx("deflate.npz")).unwrap();
    // Truncated archive (central directory lost).
    let p = dir.path().join("cut.npz");
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    assert!(Npz::open(&p, &l).is_err());
    // Corrupted deflate stream: either the inflater or zip's CRC check must fail.
    let mut bad = bytes.clone();
    for b in &mut bad[60..120] {
        *b ^= 0x5a;
    }
    let p = dir.path().join("bad.npz");
    std::fs::write(&p, &bad).unwrap();
    let res = Npz::open(&p, &l).and_then(|mut z| z.array("depth")); // first member
    assert!(res.is_err());
    // Member larger than the limit.
    let tiny = Limits { max_array_bytes: 16, ..l };
    let mut z = Npz::open(&fx("stored.npz"), &tiny).unwrap();
    assert!(matches!(z.array("depth").unwrap_err().kind, ErrorKind::TooLarge { .. }));
}
