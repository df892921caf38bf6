//! Ground-truth self-consistency of synthetic scenes.
//!
//! Depth of frame i is unprojected with K_i, moved to frame j with
//! cam_j_from_world * world_from_cam_i, projected with K_j, and compared with the analytic
//! z-depth the scene ray-casts through that exact sub-pixel location of frame j. Points that
//! frame j sees occluded (analytic depth more than 0.1 % nearer) are skipped; every other point
//! counts, so grazing silhouette points stay in the statistics. Run with `--nocapture` to see
//! the measured medians.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use geloc_core::{DepthMap, Intrinsics, WorldFromCam};
use geloc_synth::neutral::{depth_to_mm, DEPTH_PNG_SCALE};
use geloc_synth::{Rig, Scene, SceneSpec};
use nalgebra::Point3;

struct Stats {
    errors: Vec<f64>,
    occluded: usize,
}

impl Stats {
    fn quantile(&mut self, q: f64) -> f64 {
        self.errors.sort_by(f64::total_cmp);
        self.errors[((self.errors.len() - 1) as f64 * q).round() as usize]
    }
}

/// Transfer every `stride`-th valid pixel of frame i into frame j. `relative`: error divided
/// by the predicted depth; otherwise absolute metres.
fn transfer(scene: &Scene, depths: &[DepthMap], stride: usize, relative: bool) -> Stats {
    let mut stats = Stats { errors: Vec::new(), occluded: 0 };
    let (w, h) = (scene.spec().width as f64, scene.spec().height as f64);
    let n = scene.len();
    for (i, d) in depths.iter().enumerate() {
        for j in [(i + 1) % n, (i + 2) % n] {
            if i == j {
                continue;
            }
            let (vi, vj) = (scene.view(i).unwrap(), scene.view(j).unwrap());
            let cj_from_ci = vj.world_from_cam.inverse() * vi.world_from_cam;
            for v in (0..d.height()).step_by(stride) {
                for u in (0..d.width()).step_by(stride) {
                    let Some(z) = d.get(u, v) else { continue };
                    let p = cj_from_ci.apply(&vi.intrinsics.unproject(
                        u as f64,
                        v as f64,
                        f64::from(z),
                    ));
                    let Some(q) = vj.intrinsics.project(&p) else { continue };
                    if q.x < -0.5 || q.y < -0.5 || q.x > w - 0.5 || q.y > h - 0.5 {
                        continue;
                    }
                    let Some(analytic) = scene.depth_at(j, q.x, q.y).unwrap() else { continue };
                    if analytic < p.z * (1.0 - 1e-3) {
                        stats.occluded += 1;
                        continue;
                    }
                    let err = (analytic - p.z).abs();
                    stats.errors.push(if relative { err / p.z } else { err });
                }
            }
        }
    }
    stats
}

fn scene(rig: Rig) -> Scene {
    Scene::generate(&SceneSpec::new(rig, 6, 120, 90, 11)).unwrap()
}

#[test]
fn f32_depth_transfers_exactly_between_frames() {
    for rig in Rig::ALL {
        let scene = scene(rig);
        let depths: Vec<DepthMap> =
            scene.render_all().unwrap().into_iter().map(|f| f.depth).collect();
        let mut s = transfer(&scene, &depths, 2, true);
        let (count, median, p90) = (s.errors.len(), s.quantile(0.5), s.quantile(0.9));
        println!(
            "{rig}: f32 depth transfer: {count} points, {} occluded, median rel err {median:.3e}, \
             p90 {p90:.3e}",
            s.occluded
        );
        assert!(count > 2000, "{rig}: only {count} points compared");
        assert!(median < 1e-5, "{rig}: median relative error {median:.3e}");
        assert!(p90 < 1e-5, "{rig}: p90 relative error {p90:.3e}");
    }
}

#[test]
fn millimetre_depth_transfers_within_quantisation_step() {
    for rig in Rig::ALL {
        let scene = scene(rig);
        let depths: Vec<DepthMap> = scene
            .render_all()
            .unwrap()
            .into_iter()
            .map(|f| {
                let mm = depth_to_mm(&f.depth);
                DepthMap::from_u16(f.width, f.height, &mm.data, DEPTH_PNG_SCALE).unwrap()
            })
            .collect();
        let mut s = transfer(&scene, &depths, 2, false);
        let (count, median) = (s.errors.len(), s.quantile(0.5));
        println!("{rig}: mm depth transfer: {count} points, median abs err {:.3} mm", median * 1e3);
        assert!(count > 2000, "{rig}: only {count} points compared");
        assert!(median < DEPTH_PNG_SCALE, "{rig}: median abs error {median} m");
    }
}

#[test]
fn unprojected_depth_lies_on_scene_surfaces() {
    for rig in Rig::ALL {
        let scene = scene(rig);
        let frame = scene.render_frame(1).unwrap();
        let (k, pose): (Intrinsics, WorldFromCam) = (frame.intrinsics, frame.world_from_cam);
        let mut worst: f64 = 0.0;
        for v in 0..frame.height {
            for u in 0..frame.width {
                if let Some(z) = frame.depth.get(u, v) {
                    let p = pose.apply(&k.unproject(u as f64, v as f64, f64::from(z)));
                    worst = worst.max(scene.surface_distance(&p) / f64::from(z));
                }
            }
        }
        println!("{rig}: worst surface distance / depth {worst:.3e}");
        assert!(worst < 1e-6, "{rig}: a depth point is {worst:.3e} * z off every surface");
    }
}

#[test]
fn rendered_depth_is_the_analytic_depth_at_pixel_centres() {
    let scene = scene(Rig::Indoor);
    let frame = scene.render_frame(2).unwrap();
    for v in (0..frame.height).step_by(7) {
        for u in (0..frame.width).step_by(5) {
            let analytic = scene.depth_at(2, u as f64, v as f64).unwrap().map_or(0.0, |d| d as f32);
            assert_eq!(frame.depth.data()[v * frame.width + u], analytic, "pixel ({u}, {v})");
        }
    }
}

#[test]
fn cameras_see_content_and_sit_outside_solids() {
    for rig in Rig::ALL {
        for seed in 0..4 {
            let scene = Scene::generate(&SceneSpec::new(rig, 10, 64, 48, seed)).unwrap();
            for (i, view) in scene.views().iter().enumerate() {
                let eye = Point3::from(view.world_from_cam.translation());
                assert!(
                    !scene.objects().iter().any(|o| o.shape.contains(&eye)),
                    "{rig} seed {seed} frame {i}: camera inside a solid"
                );
                let f = scene.render_frame(i).unwrap();
                let valid = f.depth.valid_count() as f64 / (64.0 * 48.0);
                assert!(valid > 0.3, "{rig} seed {seed} frame {i}: only {valid:.2} has depth");
            }
        }
    }
}

#[test]
fn holes_remove_depth_but_not_geometry() {
    let with = Scene::generate(&SceneSpec::new(Rig::Indoor, 6, 160, 120, 5)).unwrap();
    let without =
        Scene::generate(&SceneSpec { holes: false, ..SceneSpec::new(Rig::Indoor, 6, 160, 120, 5) })
            .unwrap();
    assert_eq!(with.holes().len(), 6);
    assert!(without.holes().is_empty());
    let (mut lost, mut gained) = (0, 0);
    for i in 0..6 {
        let (a, b) = (with.render_frame(i).unwrap(), without.render_frame(i).unwrap());
        assert_eq!(a.world_from_cam, b.world_from_cam);
        for (x, y) in a.depth.data().iter().zip(b.depth.data()) {
            match (*x > 0.0, *y > 0.0) {
                (false, true) => lost += 1,
                (true, false) => gained += 1,
                (true, true) => assert_eq!(x, y),
                (false, false) => {}
            }
        }
    }
    assert!(lost > 50, "holes removed only {lost} depth pixels");
    assert_eq!(gained, 0);
}
