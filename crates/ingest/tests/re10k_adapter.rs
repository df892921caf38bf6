#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The RealEstate10K adapter on the real camera files, with a frames folder in which only some
//! timestamps have an image: frames without images are reported, not fatal.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use geloc_ingest::adapter::{Registry, SceneItem, Sink};
use geloc_ingest::formats::re10k::read_re10k;
use geloc_ingest::{AdapterError, Limits};

fn real_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/realestate10k")
}

fn png(w: u32, h: u32) -> Vec<u8> {
    let mut b = Vec::new();
    let mut enc = png::Encoder::new(&mut b, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.write_header().unwrap().write_image_data(&vec![128u8; (w * h * 3) as usize]).unwrap();
    b
}

fn setup(root: &Path) -> String {
    let clip = "0bf152ef84195293";
    std::fs::create_dir_all(root.join("test")).unwrap();
    std::fs::copy(real_dir().join(format!("{clip}.txt")), root.join(format!("test/{clip}.txt")))
        .unwrap();
    clip.to_owned()
}

#[test]
fn views_and_skips_from_real_cameras() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let clip = setup(root);
    let cams = read_re10k(&root.join(format!("test/{clip}.txt")), &Limits::default()).unwrap();
    let frames_dir = root.join("frames/test").join(&clip);
    std::fs::create_dir_all(&frames_dir).unwrap();
    // Images for the first 5 frames only; frame 3 is corrupt.
    for (i, f) in cams.frames.iter().take(5).enumerate() {
        let bytes = if i == 3 { b"garbage".to_vec() } else { png(64, 36) };
        std::fs::write(frames_dir.join(format!("{}.png", f.timestamp_us)), bytes).unwrap();
    }

    let ad = Registry::builtin().get("realestate10k").unwrap();
    assert!(!ad.metric() && !ad.has_depth());
    let scenes = ad.list_scenes(root, &Limits::default()).unwrap();
    assert_eq!(scenes.len(), 1);
    assert_eq!(scenes[0].name, format!("test/{clip}"));

    let (mut views, mut skips) = (Vec::new(), Vec::new());
    ad.read_scene(
        &scenes[0],
        &Limits::default(),
        &mut Sink::new(&mut |item| {
            match item {
                SceneItem::View(v) => views.push(v),
                SceneItem::Skipped(s) => skips.push(s),
            }
            ControlFlow::Continue(())
        }),
    )
    .unwrap();
    assert_eq!(views.len(), 4);
    assert_eq!(skips.len(), 12);
    assert_eq!(skips.iter().filter(|s| s.reason == "missing_image").count(), 11);
    let bad = skips.iter().find(|s| s.reason == "bad_image").unwrap();
    assert!(bad.path.ends_with(format!("{}.png", cams.frames[3].timestamp_us)));

    for v in &views {
        let f = cams.frames.iter().find(|f| f.timestamp_us.to_string() == v.frame_id).unwrap();
        assert_eq!((v.width, v.height), (64, 36));
        assert!(v.depth.is_none() && !v.has_depth && !v.metric);
        // De-normalised for the 64x36 frames (core's convention: pixel-centre origin).
        assert!((v.intrinsics.fx - f.fx * 64.0).abs() < 1e-9);
        assert!((v.intrinsics.fy - f.fy * 36.0).abs() < 1e-9);
        assert!((v.intrinsics.cx - (f.cx * 64.0 - 0.5)).abs() < 1e-9);
        // world_from_cam is the inverse of the stored world-to-camera matrix.
        let m = v.world_from_cam.matrix4();
        for r in 0..3 {
            for c in 0..4 {
                let prod: f64 = (0..3).map(|k| f.cam_from_world[r][k] * m[(k, c)]).sum::<f64>()
                    + if c == 3 { f.cam_from_world[r][3] } else { 0.0 };
                let want = if r == c { 1.0 } else { 0.0 };
                assert!((prod - want).abs() < 1e-6, "({r},{c}) = {prod}");
            }
        }
    }
    // Views come in timestamp order.
    let ts: Vec<u64> = views.iter().map(|v| v.frame_id.parse().unwrap()).collect();
    assert!(ts.windows(2).all(|w| w[0] < w[1]));
}

#[test]
fn sink_can_stop_and_bad_roots_are_incompatible() {
    let dir = tempfile::tempdir().unwrap();
    let ad = Registry::builtin().get("realestate10k").unwrap();
    let e = ad.list_scenes(dir.path(), &Limits::default()).unwrap_err();
    assert!(matches!(e, AdapterError::Incompatible { .. }), "{e}");
    setup(dir.path());
    let scenes = ad.list_scenes(dir.path(), &Limits::default()).unwrap();
    let mut n = 0;
    ad.read_scene(
        &scenes[0],
        &Limits::default(),
        &mut Sink::new(&mut |_| {
            n += 1;
            ControlFlow::Break(())
        }),
    )
    .unwrap();
    assert_eq!(n, 1);
    // A corrupt camera file makes the scene fail with an error naming it.
    std::fs::write(dir.path().join(format!("{}.txt", scenes[0].name)), "not a url\n").unwrap();
    let e = ad
        .read_scene(
            &scenes[0],
            &Limits::default(),
            &mut Sink::new(&mut |_| ControlFlow::Continue(())),
        )
        .unwrap_err();
    assert!(e.to_string().contains("0bf152ef84195293.txt"), "{e}");
}
