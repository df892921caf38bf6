#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The six real RealEstate10K camera files in ../shared/data/real/realestate10k.

use std::path::PathBuf;

use geloc_ingest::formats::re10k::read_re10k;
use geloc_ingest::Limits;

#[test]
fn real_camera_files_parse() {
    let dir =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/realestate10k");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "txt"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 6);
    let mut worst = 0.0f64;
    for f in &files {
        let cams = read_re10k(f, &Limits::default()).unwrap();
        assert!(cams.url.starts_with("https://www.youtube.com/"), "{}", cams.url);
        // README: 16 frames per clip.
        assert_eq!(cams.frames.len(), 16, "{}", f.display());
        assert!(cams.frames.windows(2).all(|w| w[1].timestamp_us > w[0].timestamp_us));
        for fr in &cams.frames {
            let r = &fr.cam_from_world;
            for a in 0..3 {
                for b in 0..3 {
                    let dot: f64 = (0..3).map(|k| r[a][k] * r[b][k]).sum();
                    worst = worst.max((dot - f64::from(u8::from(a == b))).abs());
                }
            }
            assert_eq!(fr.k, [0.0, 0.0]);
            // Normalised intrinsics: principal point near the centre.
            assert!((fr.cx - 0.5).abs() < 0.05 && (fr.cy - 0.5).abs() < 0.05);
            let [fx, fy, cx, cy] = fr.pixel_intrinsics(640, 360);
            assert!((fx - fr.fx * 640.0).abs() < 1e-12 && (fy - fr.fy * 360.0).abs() < 1e-12);
            assert!((cx - 320.0).abs() < 32.0 && (cy - 180.0).abs() < 18.0);
        }
    }
    eprintln!("RealEstate10K: worst |R R^T - I| entry = {worst:.2e}");
    assert!(worst < 1e-6, "rotations orthonormal to 1e-6, worst {worst}");
}
