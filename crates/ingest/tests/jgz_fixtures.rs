#![allow(clippy::unwrap_used, clippy::expect_used)]
//! CO3D `.jgz` annotations written with Python's gzip + json (tests/fixtures/make_fixtures.py,
//! the way co3d's `dump_dataclass_jgzip` writes them).

use std::path::PathBuf;

use geloc_ingest::formats::jgz::{read_frame_annotations, read_sequence_annotations};
use geloc_ingest::Limits;

fn fx(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

#[test]
fn python_written_annotations() {
    let frames = read_frame_annotations(&fx("frame_annotations.jgz"), &Limits::default()).unwrap();
    assert_eq!(frames.len(), 3);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.frame_number, i as i64);
        assert_eq!(f.frame_timestamp, 0.5 * i as f64);
        assert_eq!(f.image.size, [900, 600]);
        assert_eq!(f.image.path, format!("apple/110_13051_23361/images/frame{:06}.jpg", i + 1));
        let vp = f.viewpoint.as_ref().unwrap();
        assert_eq!(vp.intrinsics_format, "ndc_isotropic");
        assert_eq!(vp.t, [0.1 * i as f64, -0.2, 3.0]);
        assert_eq!(vp.focal_length, [2.5, 2.5]);
        assert_eq!(f.mask.as_ref().unwrap().mass, Some(1000.0 * i as f64));
        assert!(f.meta.as_ref().unwrap()["frame_type"] == "train_known");
    }
    assert_eq!(frames[1].depth.as_ref().unwrap().scale_adjustment, 1.25);
    assert!(frames[2].depth.is_none());
    let seqs =
        read_sequence_annotations(&fx("sequence_annotations.jgz"), &Limits::default()).unwrap();
    assert_eq!(seqs[0].category, "apple");
    assert_eq!(seqs[0].point_cloud.as_ref().unwrap().n_points, Some(12345));
    assert_eq!(seqs[0].viewpoint_quality_score, Some(0.8));
}

#[test]
fn corrupt_jgz_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fx("frame_annotations.jgz")).unwrap();
    let p = dir.path().join("frame_annotations.jgz");
    std::fs::write(&p, &bytes[..bytes.len() - 20]).unwrap();
    let e = read_frame_annotations(&p, &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("frame_annotations.jgz"), "{e}");
    std::fs::write(&p, b"").unwrap();
    assert!(read_frame_annotations(&p, &Limits::default()).is_err());
}
