#![allow(clippy::unwrap_used, clippy::expect_used)]
//! PFM and `.float3` readers against files written by numpy-based Python writers in the style
//! of MVSNet's `save_pfm` and robustmvd's `writeFloat` (tests/fixtures/make_fixtures.py).

use std::path::PathBuf;

use geloc_ingest::formats::float3::read_float3;
use geloc_ingest::formats::pfm::{read_pfm, write_pfm};
use geloc_ingest::Limits;

fn fx(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// `base = arange(12).reshape(3, 4) * 0.5 - 1.0` of the generator, row-major.
fn base() -> Vec<f32> {
    (0..12).map(|i| i as f32 * 0.5 - 1.0).collect()
}

#[test]
fn pfm_grey_little_endian_and_colour_big_endian() {
    let g = read_pfm(&fx("grey_le.pfm"), &Limits::default()).unwrap();
    assert_eq!((g.width, g.height, g.channels, g.little_endian), (4, 3, 1, true));
    assert_eq!(g.data, base(), "rows must come back top-to-bottom");
    let c = read_pfm(&fx("colour_be.pfm"), &Limits::default()).unwrap();
    assert_eq!((c.width, c.height, c.channels, c.little_endian), (4, 3, 3, false));
    let want: Vec<f32> = base().iter().flat_map(|&b| [b, b * 2.0, b * -3.0]).collect();
    assert_eq!(c.data, want);
    // Our writer reproduces numpy's bytes exactly (header spelled the same way).
    for (f, img) in [("grey_le.pfm", &g), ("colour_be.pfm", &c)] {
        let mut ours = Vec::new();
        write_pfm(&mut ours, img).unwrap();
        assert_eq!(ours, std::fs::read(fx(f)).unwrap(), "{f}");
    }
}

#[test]
fn float3_2d_and_3d() {
    let d = read_float3(&fx("depth_2d.float3"), &Limits::default()).unwrap();
    assert_eq!(d.shape, vec![3, 4]);
    assert_eq!(d.data, base());
    let f = read_float3(&fx("flow_3d.float3"), &Limits::default()).unwrap();
    assert_eq!(f.shape, vec![3, 4, 2]);
    let want: Vec<f32> = base().iter().flat_map(|&b| [b, b + 100.0]).collect();
    assert_eq!(f.data, want);
}

#[test]
fn truncated_fixture_copies_fail_with_the_path() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["grey_le.pfm", "depth_2d.float3"] {
        let bytes = std::fs::read(fx(f)).unwrap();
        let p = dir.path().join(f);
        std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
        let e = if f.ends_with(".pfm") {
            read_pfm(&p, &Limits::default()).unwrap_err()
        } else {
            read_float3(&p, &Limits::default()).unwrap_err()
        };
        assert!(e.to_string().contains(f) && e.to_string().contains("truncated"), "{e}");
    }
}
