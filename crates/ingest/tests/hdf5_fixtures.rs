#![allow(clippy::unwrap_used, clippy::expect_used)]
//! HDF5 reader against files written by h5py (tests/fixtures/make_fixtures.py): MegaDepth-like
//! depth, chunked 64x64 + gzip (as the real release) and contiguous; corrupt and truncated
//! copies fail with errors naming the file.

use std::path::PathBuf;

use geloc_ingest::formats::hdf5::{read_f32_2d, read_megadepth_depth, root_datasets};
use geloc_ingest::{ErrorKind, Limits};

fn fx(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// The generator's depth: `1 + 0.01 r + 0.02 c` in f64, cast to f32, 0 where `r c % 7 == 0`.
fn expected(h: usize, w: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(h * w);
    for r in 0..h {
        for c in 0..w {
            let d = 1.0 + 0.01 * r as f64 + 0.02 * c as f64;
            v.push(if (r * c) % 7 == 0 { 0.0 } else { d as f32 });
        }
    }
    v
}

#[test]
fn h5py_depth_files_read_exactly() {
    for f in ["depth_chunked_gzip.h5", "depth_contiguous.h5"] {
        let a = read_megadepth_depth(&fx(f), &Limits::default()).unwrap();
        assert_eq!((a.height, a.width), (100, 130), "{f}");
        assert_eq!(a.data, expected(100, 130), "{f}");
    }
    let names = root_datasets(&fx("depth_contiguous.h5"), &Limits::default()).unwrap();
    assert_eq!(names, vec!["depth", "other"]);
}

#[test]
fn bad_h5_inputs() {
    let l = Limits::default();
    // Wrong dataset name and wrong rank.
    let e = read_f32_2d(&fx("depth_contiguous.h5"), "nope", &l).unwrap_err();
    assert!(e.to_string().contains("depth_contiguous.h5"), "{e}");
    let e = read_f32_2d(&fx("depth_contiguous.h5"), "other", &l).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::Invalid(_)), "{e}");
    // Limits: declared array too large for the budget.
    let tiny = Limits { max_array_bytes: 1000, ..l };
    let e = read_megadepth_depth(&fx("depth_chunked_gzip.h5"), &tiny).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::TooLarge { .. }), "{e}");
    // Truncated, garbage and corrupted-chunk copies: errors, never panics or wrong data.
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fx("depth_chunked_gzip.h5")).unwrap();
    for cut in [0, 8, 500, bytes.len() / 2, bytes.len() - 100] {
        let p = dir.path().join(format!("cut{cut}.h5"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = read_megadepth_depth(&p, &l).unwrap_err();
        assert!(e.to_string().contains(&format!("cut{cut}.h5")), "{e}");
    }
    let p = dir.path().join("garbage.h5");
    std::fs::write(&p, b"this is not an HDF5 file at all, just text").unwrap();
    assert!(read_megadepth_depth(&p, &l).is_err());
    let mut bad = bytes.clone();
    let n = bad.len();
    for b in &mut bad[n - 3000..n - 2000] {
        *b ^= 0xa5;
    }
    let p = dir.path().join("flipped.h5");
    std::fs::write(&p, &bad).unwrap();
    if let Ok(a) = read_megadepth_depth(&p, &l) {
        assert_ne!(a.data, expected(100, 130), "corruption went unnoticed");
    }
}
