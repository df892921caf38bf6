#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Habitat (DUSt3R renderer output): synthetic scenes written in the native layout
//! (geloc-layouts) and read back by the adapter equal the ground truth within half-float
//! quantisation; non-finite poses are skipped and counted; bad input is reported.

mod common;

use common::*;
use geloc_ingest::adapter::Registry;
use geloc_ingest::adapters::habitat::read_scene_list;
use geloc_ingest::Limits;
use geloc_layouts::LayoutSpec;

fn write(root: &std::path::Path, scenes: usize, frames: usize) {
    let spec = LayoutSpec { scenes, frames, width: None, height: None, seed: 5 };
    geloc_layouts::get("habitat").unwrap().write(&spec, root).unwrap();
}

#[test]
fn round_trip_and_cross_frame_consistency() {
    let dir = tmp();
    write(dir.path(), 2, 10);
    let ad = Registry::builtin().get("habitat").unwrap();
    assert!(ad.metric() && ad.has_depth());
    let scenes = ingest(ad, dir.path());
    assert_eq!(scenes.len(), 2);
    let mut m = Maxima::default();
    let mut worst_cross = 0.0f64;
    for (name, views, skips) in &scenes {
        assert!(skips.is_empty(), "{skips:?}");
        assert_eq!(views.len(), 10);
        assert_eq!(views[0].frame_id, "000000_1");
        compare(views, &ground_truth(dir.path(), name), &mut m);
        assert_eq!(m.valid_mismatch, 0, "validity differs");
        let (med, n) = cross_frame(views);
        assert!(n > 100, "{n} samples");
        worst_cross = worst_cross.max(med);
        let (bad, _) = cross_frame(&with_inverted_poses(views));
        assert!(bad > 1e-2, "inverted poses must be caught ({bad})");
    }
    let list =
        read_scene_list(&dir.path().join("Habitat_all_scenes.txt"), &Limits::default()).unwrap();
    assert_eq!(list.len(), 4);
    assert_eq!(list[0], (scenes[0].0.clone(), "000000".to_owned()));
    eprintln!(
        "habitat: {} views, max |K| err {:.2e} px, max pose err {:.2e}, depth max abs {:.2e} m \
         rel {:.2e} (f16), cross-frame median rel err (worst scene) {:.2e}",
        m.frames, m.k_px, m.pose, m.depth_abs, m.depth_rel, worst_cross
    );
    assert!(m.k_px < 1e-6 && m.pose < 1e-9, "{m:?}");
    assert!(m.depth_rel <= 1.0 / 2048.0 + 1e-7, "half float: relative error <= 2^-11");
    assert!(worst_cross < 1e-3, "cross-frame median {worst_cross}");
}

#[test]
fn non_finite_poses_and_bad_input() {
    let dir = tmp();
    let root = dir.path();
    write(root, 1, 10);
    let ad = Registry::builtin().get("habitat").unwrap();
    let scene = ad.list_scenes(root, &Limits::default()).unwrap()[0].name.clone();
    let s = root.join(&scene);
    let edit = |id: &str, f: &dyn Fn(String) -> String| {
        let p = s.join(format!("{id}_camera_params.json"));
        std::fs::write(&p, f(std::fs::read_to_string(&p).unwrap())).unwrap();
    };
    // Python's json.dump writes non-finite floats as bare NaN / Infinity tokens.
    fn first_value(key: &str, token: &'static str) -> impl Fn(String) -> String {
        let key = format!("\"{key}\": [");
        move |t: String| {
            let i = t.find(&key).unwrap() + key.len();
            let i = i + usize::from(t[i..].starts_with('['));
            let j = t[i..].find(',').unwrap() + i;
            format!("{}{token}{}", &t[..i], &t[j..])
        }
    }
    edit("000000_2", &first_value("t_cam2world", "NaN"));
    edit("000000_3", &first_value("R_cam2world", "-Infinity"));
    edit("000000_4", &|t| t.replacen("\"size\": [128, 128]", "\"size\": [128, 96]", 1));
    edit("000000_5", &|t| t.replacen("\"camera_intrinsics\": [[", "\"camera_intrinsics\": [[-", 1));
    std::fs::remove_file(s.join("000001_1.jpeg")).unwrap();
    let b = std::fs::read(s.join("000001_2_depth.exr")).unwrap();
    std::fs::write(s.join("000001_2_depth.exr"), &b[..b.len() / 2]).unwrap();
    std::fs::remove_file(s.join("000001_3_depth.exr")).unwrap();
    let small = geloc_ingest::formats::exr::encode_exr_depth(4, 4, &[1.0; 16], true).unwrap();
    std::fs::write(s.join("000001_4_depth.exr"), small).unwrap();
    std::fs::write(s.join("000001_5_camera_params.json"), "{\"size\": [1, 2]").unwrap();

    let (views, skips) = ingest_scene(ad, root, &scene).unwrap();
    let reasons: Vec<(&str, &str)> =
        skips.iter().map(|k| (k.frame_id.as_deref().unwrap(), k.reason)).collect();
    assert_eq!(
        reasons,
        vec![
            ("000000_2", "non_finite_pose"),
            ("000000_3", "non_finite_pose"),
            ("000000_4", "size_mismatch"),
            ("000000_5", "invalid_camera"),
            ("000001_1", "missing_image"),
            ("000001_2", "bad_depth"),
            ("000001_3", "missing_depth"),
            ("000001_4", "depth_size_mismatch"),
            ("000001_5", "bad_camera"),
        ]
    );
    let nonfinite = skips.iter().filter(|k| k.reason == "non_finite_pose").count();
    assert_eq!(nonfinite, 2);
    eprintln!("habitat: {nonfinite} non-finite pose(s) skipped and counted");
    assert!(skips[0].detail.contains("000000_2_camera_params.json"), "{}", skips[0].detail);
    assert!(skips[5].detail.contains("000001_2_depth.exr"), "{}", skips[5].detail);
    assert_eq!(views.len(), 1);
    assert_eq!(views[0].frame_id, "000000_1");
    let e = ad.list_scenes(&root.join("nothing"), &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("not a habitat layout"), "{e}");
}
