#![allow(clippy::unwrap_used, clippy::expect_used)]
//! CO3Dv2 round trip: `geloc_layouts` CO3D writer -> co3d adapter -> views equal to the
//! ground truth (K 1e-6 px, pose 1e-9, depth float16 relative 1e-3), cross-frame depth
//! consistency, set lists, a Python (gzip + json) written annotation file, and bad input.

mod common;

use std::io::Write;
use std::path::Path;

use common::{compare_scene as compare, cross_frame, read_scene, try_read_scene};
use geloc_ingest::adapter::Adapter;
use geloc_ingest::adapters::co3d::{read_set_lists, Co3d};
use geloc_ingest::Limits;
use geloc_layouts::LayoutSpec;

fn write_layout(dir: &Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: Some(160), height: Some(120), seed: 3 };
    geloc_layouts::get("co3d").unwrap().write(&spec, dir).unwrap();
}

#[test]
fn co3d_round_trip_matches_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 2, 6);
    let a = Co3d;
    let scenes = a.list_scenes(dir.path(), &Limits::default()).unwrap();
    assert_eq!(scenes.len(), 2);
    for s in &scenes {
        let r = read_scene(&a, s);
        assert!(r.skips.is_empty(), "{:?}", r.skips);
        let m = compare(dir.path(), &s.name, &r.views);
        let (med, n) = cross_frame(&r.views);
        println!(
            "co3d {}: {} frames, max |dK| = {:.3e} px, max |dpose| = {:.3e}, depth max rel = {:.3e} \
             (abs {:.3e}) over {} px, valid mismatches {}, cross-frame median rel = {:.3e} over {} px",
            s.name, m.frames, m.k_px, m.pose, m.depth_rel, m.depth_abs, m.depth_pixels,
            m.valid_mismatch, med, n
        );
        assert_eq!(m.frames, 6);
        assert!(m.k_px < 1e-6, "K error {}", m.k_px);
        assert!(m.pose < 1e-9, "pose error {}", m.pose);
        assert!(m.depth_rel < 1e-3, "depth error {}", m.depth_rel);
        assert_eq!(m.valid_mismatch, 0, "depth mask not applied");
        assert!(m.depth_pixels > 1000);
        assert!(n > 200, "too few cross-frame samples: {n}");
        assert!(med < 1e-3, "cross-frame median {med}");
        assert!(r.views.iter().all(|v| !v.metric && v.has_depth));
    }
}

#[test]
fn co3d_set_lists_are_read() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 1, 8);
    let sl = read_set_lists(&dir.path().join("teddybear"), &Limits::default()).unwrap();
    let m = &sl["set_lists_fewview_train"];
    assert_eq!(m.len(), 8);
    let seq = geloc_layouts::layouts::co3d::sequence_name(0);
    assert_eq!(m[&(seq.clone(), 3)], "test");
    assert_eq!(m[&(seq, 0)], "train");
}

/// An annotation file written by Python's gzip + json (the reference writer) is read the same.
#[test]
fn co3d_python_written_annotations() {
    let py = common::venv_python();
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 1, 4);
    let fa = dir.path().join("teddybear/frame_annotations.jgz");
    // Re-write the annotations with Python (decompress, parse, dump, gzip) and compare views.
    let a = Co3d;
    let scene = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(0);
    let before = read_scene(&a, &scene).views;
    let status = std::process::Command::new(&py)
        .arg("-c")
        .arg(
            "import gzip, json, sys\n\
             p = sys.argv[1]\n\
             d = json.load(gzip.open(p, 'rt'))\n\
             with gzip.open(p, 'wt') as f: json.dump(d, f)\n",
        )
        .arg(&fa)
        .status()
        .unwrap();
    assert!(status.success());
    let after = read_scene(&a, &scene).views;
    assert_eq!(before.len(), after.len());
    for (x, y) in before.iter().zip(&after) {
        assert_eq!(x.intrinsics, y.intrinsics);
        assert_eq!(x.world_from_cam.matrix4(), y.world_from_cam.matrix4());
        assert_eq!(x.depth, y.depth);
    }
}

#[test]
fn co3d_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    write_layout(dir.path(), 1, 5);
    let a = Co3d;
    let scene = a.list_scenes(dir.path(), &Limits::default()).unwrap().remove(0);
    let seq = dir.path().join("teddybear").join(geloc_layouts::layouts::co3d::sequence_name(0));
    // frame 0: image missing; frame 1: truncated depth PNG; frame 2: corrupt JPEG;
    // frame 3: depth of the wrong size.
    std::fs::remove_file(seq.join("images/frame000001.jpg")).unwrap();
    let d2 = seq.join("depths/frame000002.jpg.geometric.png");
    let bytes = std::fs::read(&d2).unwrap();
    std::fs::write(&d2, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(seq.join("images/frame000003.jpg"), b"\xff\xd8garbage").unwrap();
    let small = seq.join("depths/frame000004.jpg.geometric.png");
    let mut f = std::fs::File::create(&small).unwrap();
    let mut enc = png::Encoder::new(&mut f, 4, 4);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    enc.write_header().unwrap().write_image_data(&[0u8; 32]).unwrap();
    f.flush().unwrap();
    let r = read_scene(&a, &scene);
    let reasons: Vec<_> = r.skips.iter().map(|s| (s.frame_id.clone().unwrap(), s.reason)).collect();
    println!("co3d bad input skips: {reasons:?}");
    assert_eq!(r.views.len(), 1);
    assert_eq!(reasons[0], ("000000".into(), "missing_image"));
    assert_eq!(reasons[1], ("000001".into(), "bad_depth"));
    assert_eq!(reasons[2], ("000002".into(), "bad_image"));
    assert_eq!(reasons[3], ("000003".into(), "depth_size_mismatch"));
    assert!(r.skips[1].path.ends_with("frame000002.jpg.geometric.png"));
    assert!(r.skips[1].detail.contains("frame000002.jpg.geometric.png"));

    // Non-orthonormal rotation and a bad intrinsics_format: frame-level skips naming the file.
    let fa = dir.path().join("teddybear/frame_annotations.jgz");
    let raw = std::fs::read(&fa).unwrap();
    let mut json = String::new();
    std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(&raw[..]), &mut json).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v[4]["viewpoint"]["R"][0][0] = serde_json::json!(3.0);
    v[3]["viewpoint"]["intrinsics_format"] = serde_json::json!("ndc_bogus");
    v[2]["viewpoint"] = serde_json::Value::Null;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    enc.write_all(v.to_string().as_bytes()).unwrap();
    std::fs::write(&fa, enc.finish().unwrap()).unwrap();
    std::fs::copy(seq.join("images/frame000002.jpg"), seq.join("images/frame000003.jpg")).ok();
    let r = read_scene(&a, &scene);
    let reasons: Vec<_> = r.skips.iter().map(|s| s.reason).collect();
    assert!(reasons.contains(&"invalid_pose"), "{reasons:?}");
    assert!(r.skips.iter().all(|s| !s.detail.is_empty()));

    // Corrupt annotation file: the scene fails with an error naming it.
    std::fs::write(&fa, b"\x1f\x8bnot gzip").unwrap();
    let e = try_read_scene(&a, &scene).err().unwrap().to_string();
    assert!(e.contains("frame_annotations.jgz"), "{e}");
    // Not a CO3D root.
    let empty = tempfile::tempdir().unwrap();
    assert!(a.list_scenes(empty.path(), &Limits::default()).is_err());
}
