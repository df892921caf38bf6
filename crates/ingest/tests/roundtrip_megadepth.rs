#![allow(clippy::unwrap_used, clippy::expect_used)]
//! MegaDepth round trip: `geloc_layouts` MegaDepth writer (hdf5-pure depth, COLMAP text and
//! binary models) -> megadepth adapter -> views equal to the ground truth (K 1e-6 px, pose
//! 1e-9, depth exact f32), cross-frame consistency, h5py-written depth files, the mask-only
//! heuristic and bad input.

mod common;

use std::path::Path;

use common::{compare_scene as compare, cross_frame, read_scene, try_read_scene};
use geloc_ingest::adapter::Adapter;
use geloc_ingest::adapters::megadepth::{is_mask_only, MegaDepth};
use geloc_ingest::Limits;
use geloc_layouts::LayoutSpec;

fn write_layout(dir: &Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: Some(160), height: Some(120), seed: 5 };
    geloc_layouts::get("megadepth").unwrap().write(&spec, dir).unwrap();
}

#[test]
fn megadepth_round_trip_text_and_binary_models() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 2, 6);
    assert!(dir.path().join("0001/dense0/sparse/cameras.txt").is_file());
    assert!(dir.path().join("0015/dense0/sparse/cameras.bin").is_file());
    let a = MegaDepth;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    let names: Vec<_> = scenes.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["0001/dense0", "0015/dense0"]);
    for s in &scenes {
        let r = read_scene(&a, s);
        assert!(r.skips.is_empty(), "{:?}", r.skips);
        // The last frame's h5 is a foreground mask: a view without depth.
        assert!(r.views.last().unwrap().depth.is_none());
        let m = compare(dir.path(), &s.name, &r.views);
        let (med, n) = cross_frame(&r.views);
        println!(
            "megadepth {}: {} frames, max |dK| = {:.3e} px, max |dpose| = {:.3e}, depth max abs = \
             {:.3e} over {} px, valid mismatches {}, cross-frame median rel = {:.3e} over {} px",
            s.name, m.frames, m.k_px, m.pose, m.depth_abs, m.depth_pixels, m.valid_mismatch, med, n
        );
        assert!(m.k_px < 1e-6, "K {}", m.k_px);
        assert!(m.pose < 1e-9, "pose {}", m.pose);
        assert_eq!(m.depth_abs, 0.0);
        assert_eq!(m.valid_mismatch, 0);
        assert!(m.depth_pixels > 1000);
        assert!(n > 100, "cross-frame samples {n}");
        assert!(med < 1e-4, "cross-frame median {med}");
        assert!(r.views.iter().all(|v| !v.metric));
    }
}

/// Depth files written by h5py (the reference HDF5 writer, chunked 64x64 + gzip like the real
/// release) read back to the same views.
#[test]
fn megadepth_h5py_written_depth() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 1, 3);
    let a = MegaDepth;
    let scene = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(0);
    let before = read_scene(&a, &scene).views;
    let depths = dir.path().join("0001/dense0/depths");
    let status = std::process::Command::new(common::venv_python())
        .arg("-c")
        .arg(
            "import h5py, sys, glob, numpy as np\n\
             for p in sorted(glob.glob(sys.argv[1] + '/*.h5')):\n\
             \x20   d = np.array(h5py.File(p, 'r')['depth'])\n\
             \x20   assert d.dtype == np.float32 and d.ndim == 2\n\
             \x20   with h5py.File(p, 'w') as f: f.create_dataset('depth', data=d, chunks=(64, 64), compression='gzip')\n",
        )
        .arg(&depths)
        .status()
        .unwrap();
    assert!(status.success(), "h5py rewrite failed");
    let after = read_scene(&a, &scene).views;
    assert_eq!(before.len(), after.len());
    for (x, y) in before.iter().zip(&after) {
        assert_eq!(x.depth, y.depth, "{}", x.frame_id);
    }
    assert!(after[0].depth.as_ref().unwrap().valid_count() > 1000);
}

#[test]
fn megadepth_mask_heuristic() {
    // D2-Net: < 100 KiB at 1600x1200 is a mask; a large genuine depth map is not.
    let depth: Vec<f32> = (0..100).map(|i| 1.5 + i as f32 * 0.01).collect();
    assert!(is_mask_only(50 * 1024, 1600, 1200, &depth));
    assert!(!is_mask_only(400 * 1024, 1600, 1200, &depth));
    assert!(!is_mask_only(40 * 1024, 160, 120, &depth));
    assert!(is_mask_only(40 * 1024, 160, 120, &[0.0, 1.0, 1.0]));
}

#[test]
fn megadepth_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 1, 5);
    let a = MegaDepth;
    let scene = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(0);
    let dense = dir.path().join("0001/dense0");
    let names: Vec<String> = (0..5)
        .map(|i| geloc_layouts::layouts::megadepth::image_name(i).trim_end_matches(".jpg").into())
        .collect();
    // 0: image missing; 1: truncated h5; 2: corrupt JPEG; 3: depth of the wrong size.
    std::fs::remove_file(dense.join(format!("imgs/{}.jpg", names[0]))).unwrap();
    let h1 = dense.join(format!("depths/{}.h5", names[1]));
    let b = std::fs::read(&h1).unwrap();
    std::fs::write(&h1, &b[..b.len() / 2]).unwrap();
    std::fs::write(dense.join(format!("imgs/{}.jpg", names[2])), b"\xff\xd8\xff garbage").unwrap();
    let small = geloc_layouts::layouts::megadepth::h5_depth(4, 3, &[2.0; 12]).unwrap();
    std::fs::write(dense.join(format!("depths/{}.h5", names[3])), small).unwrap();
    let r = read_scene(&a, &scene);
    let reasons: Vec<_> = r.skips.iter().map(|s| (s.frame_id.clone().unwrap(), s.reason)).collect();
    println!("megadepth bad input skips: {reasons:?}");
    assert_eq!(reasons.len(), 4);
    assert_eq!(reasons[0], (names[0].clone(), "missing_image"));
    assert_eq!(reasons[1], (names[1].clone(), "bad_depth"));
    assert!(r.skips[1].detail.contains(".h5"), "{}", r.skips[1].detail);
    assert_eq!(reasons[2], (names[2].clone(), "bad_image"));
    assert_eq!(reasons[3], (names[3].clone(), "depth_size_mismatch"));
    assert_eq!(r.views.len(), 1);

    // A distorted (SIMPLE_RADIAL) camera and a non-unit quaternion are frame skips.
    let sparse = dense.join("sparse");
    let cams = std::fs::read_to_string(sparse.join("cameras.txt")).unwrap();
    let mut lines: Vec<String> = cams.lines().map(String::from).collect();
    let i = lines.iter().position(|l| l.starts_with("5 ")).unwrap();
    lines[i] = "5 SIMPLE_RADIAL 160 120 100 80 60 0.01".into();
    std::fs::write(sparse.join("cameras.txt"), lines.join("\n") + "\n").unwrap();
    let imgs = std::fs::read_to_string(sparse.join("images.txt")).unwrap();
    let imgs: Vec<String> = imgs
        .lines()
        .map(|l| {
            if l.starts_with("4 ") {
                let mut t: Vec<String> = l.split(' ').map(String::from).collect();
                t[1] = "3.0".into();
                t.join(" ")
            } else {
                l.to_owned()
            }
        })
        .collect();
    std::fs::write(sparse.join("images.txt"), imgs.join("\n") + "\n").unwrap();
    let r = read_scene(&a, &scene);
    let reasons: Vec<_> = r.skips.iter().map(|s| s.reason).collect();
    assert!(reasons.contains(&"invalid_intrinsics"), "{reasons:?}");
    assert!(reasons.contains(&"invalid_pose"), "{reasons:?}");
    assert!(r.views.is_empty());

    // Missing model: the scene fails naming the directory.
    std::fs::remove_dir_all(&sparse).unwrap();
    let e = try_read_scene(&a, &scene).err().unwrap().to_string();
    assert!(e.contains("sparse"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    assert!(a.list_scenes(empty.path(), &Limits::default()).is_err());
}
