#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Property tests: projection, transforms, crop / scale / plan updates of K.

use geloc_core::resolution::{grid_aligned_crop, plan_crop_resize, Bucket, Rescale};
use geloc_core::transform::{cam1_from_cam2, cam2_from_cam1, World};
use geloc_core::{CamFromWorld, Intrinsics, Transform, WorldFromCam};
use nalgebra::{Isometry3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn rotation() -> impl Strategy<Value = UnitQuaternion<f64>> {
    (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64)
        .prop_map(|(x, y, z)| UnitQuaternion::new(Vector3::new(x, y, z)))
}

fn pose() -> impl Strategy<Value = WorldFromCam> {
    (rotation(), -50.0..50.0f64, -50.0..50.0f64, -50.0..50.0f64).prop_map(|(q, x, y, z)| {
        WorldFromCam::from_isometry(Isometry3::from_parts(Translation3::new(x, y, z), q))
    })
}

fn intrinsics() -> impl Strategy<Value = Intrinsics> {
    (50.0..2000.0f64, 0.8..1.25f64, 100.0..1000.0f64, 100.0..800.0f64)
        .prop_map(|(f, a, cx, cy)| Intrinsics::new(f, f * a, cx, cy).unwrap())
}

proptest! {
    #[test]
    fn project_unproject(k in intrinsics(), u in -100.0..2000.0f64, v in -100.0..1500.0f64,
                         z in 0.01..500.0f64) {
        let p = k.unproject(u, v, z);
        prop_assert!((p.z - z).abs() == 0.0);
        let q = k.project(&p).unwrap();
        prop_assert!((q.x - u).abs() < 1e-9 && (q.y - v).abs() < 1e-9);
    }

    #[test]
    fn pose_times_inverse_is_identity(p in pose()) {
        let id: Transform<World, World> = p * p.inverse();
        prop_assert!((id.matrix4() - Matrix4::identity()).abs().max() < 1e-12);
        let c: CamFromWorld = p.inverse();
        let x = Point3::new(1.5, -2.0, 7.0);
        prop_assert!((p.apply(&c.apply(&x)) - x).norm() < 1e-10);
    }

    #[test]
    fn relative_poses_are_inverse(a in pose(), b in pose()) {
        let r21 = cam2_from_cam1(&a, &b);
        let r12 = cam1_from_cam2(&a, &b);
        prop_assert!(((r21 * r12).matrix4() - Matrix4::identity()).abs().max() < 1e-10);
        // A camera-1 point, moved to the world by a and back by b, equals r21 applied to it.
        let x = Point3::new(0.3, -0.2, 4.0);
        let via_world = b.inverse().apply(&a.apply(&x));
        prop_assert!((r21.apply(&x) - via_world).norm() < 1e-10);
    }

    #[test]
    fn crop_and_scale_follow_pixels(k in intrinsics(), s in 0.1..4.0f64, x0 in 0.0..300.0f64,
                                    y0 in 0.0..300.0f64, px in -1.0..1.0f64, py in -1.0..1.0f64) {
        let p = Point3::new(px, py, 3.0);
        let uv = k.project(&p).unwrap();
        let c = k.cropped(x0, y0).project(&p).unwrap();
        prop_assert!((c.x - (uv.x - x0)).abs() < 1e-9 && (c.y - (uv.y - y0)).abs() < 1e-9);
        // Resizing moves pixel edges by s: centre u -> (u + 0.5) s - 0.5.
        let r = k.scaled(s, s).project(&p).unwrap();
        prop_assert!((r.x - ((uv.x + 0.5) * s - 0.5)).abs() < 1e-9);
        prop_assert!((r.y - ((uv.y + 0.5) * s - 0.5)).abs() < 1e-9);
    }

    #[test]
    fn plan_k_matches_plan_pixel_map(w in 200usize..2000, h in 200usize..2000,
                                     fx in 100.0..2000.0f64, dx in -0.2..0.2f64, dy in -0.2..0.2f64,
                                     bucket in 0usize..5, flip: bool, jitter in 0usize..32,
                                     px in -0.5..0.5f64, py in -0.5..0.5f64) {
        let k = Intrinsics::new(fx, fx, (0.5 + dx) * w as f64, (0.5 + dy) * h as f64).unwrap();
        let b = Bucket::LANDSCAPE[bucket];
        let plan = plan_crop_resize(w, h, &k, (b.width(), b.height()), flip, jitter).unwrap();
        let (ow, oh) = plan.output_size();
        prop_assert!((ow, oh) == (b.width(), b.height()) || (oh, ow) == (b.width(), b.height()));
        // A 3D point projects with the new K to the pixel whose input location is where the
        // old K projects it.
        let p = Point3::new(px, py, 2.0);
        let out = plan.intrinsics.project(&p).unwrap();
        let inp = k.project(&p).unwrap();
        let (x, y) = plan.to_input(out.x, out.y);
        prop_assert!((x - inp.x).abs() < 1e-6 && (y - inp.y).abs() < 1e-6, "{x} {y} vs {inp}");
        // fx scales by the rescale factor only.
        prop_assert!((plan.intrinsics.fx - fx * plan.rescale.scale).abs() < 1e-9 * fx);
    }

    #[test]
    fn rescale_covers_target(w in 1usize..5000, h in 1usize..5000, tw in 16usize..600,
                             th in 16usize..600) {
        if let Ok(r) = Rescale::to_cover(w, h, tw, th) {
            prop_assert!(r.out_w >= tw && r.out_h >= th);
            prop_assert!(r.out_w as f64 <= w as f64 * r.scale && r.out_h as f64 <= h as f64 * r.scale);
        }
    }

    #[test]
    fn bucket_crops_are_grid_aligned(w in 160usize..1200, h in 160usize..1200, i in 0usize..10) {
        let b = Bucket::ALL[i];
        match grid_aligned_crop(w, h, b) {
            Ok(c) => {
                prop_assert!(c.left % 8 == 0 && c.top % 8 == 0);
                prop_assert!(c.right() <= w && c.bottom() <= h);
                // Off-centre by less than one stride.
                prop_assert!((w - c.right()).abs_diff(c.left) < 16 && (h - c.bottom()).abs_diff(c.top) < 16);
            }
            Err(_) => prop_assert!(!b.fits_in(w, h)),
        }
    }
}
