#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Real COLMAP models from ../shared/data/real/colmap: parse, then reproject every 3D point
//! into every image that observes it and compare the median error with the README's value.

use std::path::PathBuf;

use geloc_ingest::formats::colmap::{self, CameraModel, Encoding, Model};
use geloc_ingest::Limits;

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/colmap").join(rel)
}

fn rot_from_qvec(q: [f64; 4]) -> [[f64; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// Plain pinhole projection with the model's distortion (written here, independent of
/// geloc-core), in COLMAP's own pixel convention.
fn project(model: CameraModel, p: &[f64], xn: f64, yn: f64) -> [f64; 2] {
    let r2 = xn * xn + yn * yn;
    match model {
        CameraModel::SimplePinhole => [p[0] * xn + p[1], p[0] * yn + p[2]],
        CameraModel::Pinhole => [p[0] * xn + p[2], p[1] * yn + p[3]],
        CameraModel::SimpleRadial => {
            let s = 1.0 + p[3] * r2;
            [p[0] * xn * s + p[1], p[0] * yn * s + p[2]]
        }
        CameraModel::Radial => {
            let s = 1.0 + p[3] * r2 + p[4] * r2 * r2;
            [p[0] * xn * s + p[1], p[0] * yn * s + p[2]]
        }
        CameraModel::OpenCv => {
            let (k1, k2, p1, p2) = (p[4], p[5], p[6], p[7]);
            let s = 1.0 + k1 * r2 + k2 * r2 * r2;
            let xd = xn * s + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn);
            let yd = yn * s + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn;
            [p[0] * xd + p[2], p[1] * yd + p[3]]
        }
        m => panic!("model {m:?} not needed by the real test data"),
    }
}

/// Returns (median error, number of observations).
fn median_reprojection_error(m: &Model) -> (f64, usize) {
    let mut errs = Vec::new();
    for pt in m.points3d.values() {
        for obs in &pt.track {
            let img = &m.images[&obs.image_id];
            let cam = &m.cameras[&img.camera_id];
            let kp = img.points2d[obs.point2d_idx as usize];
            assert_eq!(kp.point3d_id, Some(pt.id), "track and keypoint disagree");
            let r = rot_from_qvec(img.qvec);
            let xc: Vec<f64> = (0..3)
                .map(|i| {
                    r[i][0] * pt.xyz[0] + r[i][1] * pt.xyz[1] + r[i][2] * pt.xyz[2] + img.tvec[i]
                })
                .collect();
            assert!(xc[2] > 0.0, "point {} behind camera {}", pt.id, img.id);
            let uv = project(cam.model, &cam.params, xc[0] / xc[2], xc[1] / xc[2]);
            errs.push(((uv[0] - kp.xy[0]).powi(2) + (uv[1] - kp.xy[1]).powi(2)).sqrt());
        }
    }
    errs.sort_by(f64::total_cmp);
    let n = errs.len();
    let med = if n % 2 == 1 { errs[n / 2] } else { 0.5 * (errs[n / 2 - 1] + errs[n / 2]) };
    (med, n)
}

#[test]
fn maupertuis_text_model_reprojects() {
    let m = colmap::read_model(&real("maupertuis/reconstruction"), &Limits::default()).unwrap();
    assert_eq!(m.cameras.len(), 1);
    let cam = &m.cameras[&1];
    assert_eq!((cam.model, cam.width, cam.height), (CameraModel::SimplePinhole, 1919, 1079));
    assert_eq!(m.images.len(), 4);
    assert_eq!(m.points3d.len(), 1039);
    let (med, n) = median_reprojection_error(&m);
    eprintln!("maupertuis: median reprojection error {med:.4} px over {n} observations");
    // README: "median reprojection error 0.25 px" (two decimals).
    assert!((med - 0.25).abs() < 0.005, "median {med}");
}

#[test]
fn test_colmap_bin_distorted_model_reprojects() {
    let dir = real("test_colmap_bin/sparse/0");
    let m = colmap::read_model_as(&dir, Encoding::Binary, &Limits::default()).unwrap();
    assert_eq!(m.cameras.len(), 23);
    assert!(m
        .cameras
        .values()
        .all(|c| c.model == CameraModel::SimpleRadial && (c.width, c.height) == (3031, 2006)));
    assert_eq!(m.points3d.len(), 1443);
    let (med, n) = median_reprojection_error(&m);
    eprintln!(
        "test_colmap_bin sparse: median reprojection error {med:.4} px over {n} observations"
    );
    // README: 0.74 px (distorted model).
    assert!((med - 0.74).abs() < 0.005, "median {med}");
}

#[test]
fn test_colmap_bin_undistorted_model_reprojects() {
    let dir = real("test_colmap_bin/dense/0/sparse");
    let m = colmap::read_model(&dir, &Limits::default()).unwrap();
    // Undistorted PINHOLE cameras: width 1000, heights vary per image around 658.
    assert!(m.cameras.values().all(|c| c.model == CameraModel::Pinhole && c.width == 1000));
    assert!(m.cameras.values().any(|c| c.height == 658));
    let (med, n) = median_reprojection_error(&m);
    eprintln!("test_colmap_bin dense: median reprojection error {med:.4} px over {n} observations");
    // README: 0.245 px (undistorted).
    assert!((med - 0.245).abs() < 0.0005, "median {med}");
}

#[test]
fn missing_and_corrupt_files_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let e = colmap::read_model(dir.path(), &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("cameras.txt"), "{e}");
    for f in ["cameras.bin", "images.bin", "points3D.bin"] {
        let src = real("test_colmap_bin/sparse/0").join(f);
        let bytes = std::fs::read(&src).unwrap();
        std::fs::write(dir.path().join(f), &bytes[..bytes.len() / 2]).unwrap();
    }
    let e = colmap::read_model(dir.path(), &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("cameras.bin") && e.to_string().contains("truncated"), "{e}");
}
