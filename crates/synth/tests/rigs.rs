//! Camera rigs have the shape of the datasets they imitate, and specs are validated.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use geloc_core::transform::cam2_from_cam1;
use geloc_synth::{Rig, Scene, SceneSpec, SynthError, DRIVE_CAMERAS, STEREO_BASELINE};
use nalgebra::{Matrix3, Vector3};

fn gen(rig: Rig, frames: usize, seed: u64) -> Scene {
    Scene::generate(&SceneSpec::new(rig, frames, 64, 48, seed)).unwrap()
}

#[test]
fn invalid_specs_are_rejected() {
    let bad = [
        SceneSpec::new(Rig::Orbit, 0, 64, 48, 0),
        SceneSpec::new(Rig::Stereo, 3, 64, 48, 0),
        SceneSpec::new(Rig::Orbit, 2, 0, 48, 0),
        SceneSpec::new(Rig::Orbit, 2, 64, SceneSpec::MAX_SIDE + 1, 0),
        SceneSpec::new(Rig::Orbit, 2, 8000, 8000, 0),
        SceneSpec::new(Rig::Walk, SceneSpec::MAX_FRAMES + 1, 64, 48, 0),
    ];
    for spec in bad {
        assert!(matches!(Scene::generate(&spec), Err(SynthError::InvalidSpec(_))), "{spec:?}");
    }
    let scene = gen(Rig::Orbit, 2, 0);
    assert!(matches!(
        scene.render_frame(2),
        Err(SynthError::FrameOutOfRange { index: 2, frames: 2 })
    ));
}

#[test]
fn drive_has_five_cameras_moving_forward() {
    let scene = gen(Rig::Drive, 20, 3);
    for (i, v) in scene.views().iter().enumerate() {
        assert_eq!(v.camera, DRIVE_CAMERAS[i % 5]);
        assert_eq!(v.group, i / 5);
    }
    for cam in 0..5 {
        let xs: Vec<f64> =
            (cam..20).step_by(5).map(|i| scene.views()[i].world_from_cam.translation().x).collect();
        assert!(
            xs.windows(2).all(|w| w[1] - w[0] > 0.9),
            "camera {cam} does not drive forward: {xs:?}"
        );
    }
    // At one time step the side cameras look sideways: optical axes about 90 degrees from the
    // front camera's, in opposite directions.
    let axis = |i: usize| scene.views()[i].world_from_cam.rotation().column(2).into_owned();
    let (front, left, right) = (axis(0), axis(3), axis(4));
    assert!(front.dot(&left).abs() < 0.05 && front.dot(&right).abs() < 0.05);
    assert!(front.cross(&left).z > 0.9 && front.cross(&right).z < -0.9);
}

#[test]
fn stereo_pairs_are_rectified_with_fixed_baseline() {
    let scene = gen(Rig::Stereo, 8, 4);
    for pair in 0..4 {
        let (l, r) = (&scene.views()[2 * pair], &scene.views()[2 * pair + 1]);
        assert_eq!((l.camera, r.camera, l.group, r.group), ("left", "right", pair, pair));
        assert_eq!(l.intrinsics, r.intrinsics);
        let right_from_left = cam2_from_cam1(&l.world_from_cam, &r.world_from_cam);
        assert!((right_from_left.rotation() - Matrix3::identity()).abs().max() < 1e-12);
        let t = right_from_left.translation();
        assert!((t - Vector3::new(-STEREO_BASELINE, 0.0, 0.0)).norm() < 1e-12, "{t:?}");
    }
}

#[test]
fn orbit_circles_the_object_and_walk_moves_forward() {
    let orbit = gen(Rig::Orbit, 12, 5);
    let az: Vec<f64> = orbit
        .views()
        .iter()
        .map(|v| {
            let c = v.world_from_cam.translation();
            c.y.atan2(c.x)
        })
        .collect();
    let mut steps = 0.0;
    for w in az.windows(2) {
        let d = (w[1] - w[0]).rem_euclid(std::f64::consts::TAU);
        assert!(d > 0.2 && d < 1.0, "azimuth step {d}");
        steps += d;
    }
    assert!(steps > 1.5 * std::f64::consts::PI, "orbit covers only {steps} rad");

    let walk = gen(Rig::Walk, 10, 5);
    for w in walk.views().windows(2) {
        let (a, b) = (w[0].world_from_cam, w[1].world_from_cam);
        let step = b.translation() - a.translation();
        let forward = a.rotation().column(2).into_owned();
        assert!(step.dot(&forward) > 0.3 * step.norm(), "walk step not forward");
    }
}

#[test]
fn scattered_views_vary_intrinsics_and_stay_apart() {
    let scene = gen(Rig::Scattered, 12, 6);
    let fx: Vec<f64> = scene.views().iter().map(|v| v.intrinsics.fx).collect();
    let spread =
        fx.iter().cloned().fold(f64::MIN, f64::max) / fx.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 1.2, "focal lengths barely vary: {fx:?}");
    let cx: Vec<f64> = scene.views().iter().map(|v| v.intrinsics.cx).collect();
    assert!(cx.iter().any(|&c| (c - 31.5).abs() > 0.1), "principal point never jitters");
    assert!(!Rig::Walk.dataset_has_depth() && Rig::Scattered.dataset_has_depth());
}
