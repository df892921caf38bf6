#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Property tests: every converter round-trips (canonical -> upstream -> canonical).

use geloc_core::convert::axes::{self, CameraAxes};
use geloc_core::convert::extrinsics::{self, PoseDirection};
use geloc_core::convert::{colmap, mvsnet, pytorch3d, re10k, trajectory, waymo};
use geloc_core::{Intrinsics, WorldFromCam};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn pose() -> impl Strategy<Value = WorldFromCam> {
    (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64, -50.0..50.0f64, -50.0..50.0f64, -50.0..50.0f64)
        .prop_map(|(a, b, c, x, y, z)| {
            let q = UnitQuaternion::new(Vector3::new(a, b, c));
            WorldFromCam::from_isometry(Isometry3::from_parts(Translation3::new(x, y, z), q))
        })
}

fn intrinsics() -> impl Strategy<Value = Intrinsics> {
    (50.0..2000.0f64, 0.8..1.25f64, 100.0..1000.0f64, 100.0..800.0f64)
        .prop_map(|(f, a, cx, cy)| Intrinsics::new(f, f * a, cx, cy).unwrap())
}

fn close(a: &WorldFromCam, b: &WorldFromCam) -> bool {
    (a.matrix4() - b.matrix4()).abs().max() < 1e-9
}

fn close_k(a: &Intrinsics, b: &Intrinsics) -> bool {
    [a.fx - b.fx, a.fy - b.fy, a.cx - b.cx, a.cy - b.cy].iter().all(|d| d.abs() < 1e-9)
}

proptest! {
    #[test]
    fn extrinsics_round_trip(p in pose()) {
        for dir in [PoseDirection::WorldToCam, PoseDirection::CamToWorld] {
            let m = extrinsics::to_matrix4(&p, dir);
            prop_assert!(close(&extrinsics::world_from_cam_matrix4(dir, &m).unwrap(), &p));
            let r = extrinsics::to_row_major_3x4(&p, dir);
            prop_assert!(close(&extrinsics::world_from_cam_row_major_3x4(dir, &r).unwrap(), &p));
        }
    }

    #[test]
    fn axes_round_trip(p in pose()) {
        for a in [CameraAxes::OpenCv, CameraAxes::OpenGl, CameraAxes::PyTorch3d, CameraAxes::Waymo] {
            let native = axes::world_from_native(a, &p);
            prop_assert!(close(&axes::world_from_cam(a, &native), &p));
            // Camera centres do not move; only the axes are renamed.
            prop_assert!((native.translation() - p.translation()).norm() < 1e-12);
        }
    }

    #[test]
    fn pytorch3d_round_trip(p in pose(), k in intrinsics(), w in 64usize..2000, h in 64usize..2000) {
        let (r, t) = pytorch3d::to_pytorch3d(&p);
        prop_assert!(close(&pytorch3d::world_from_cam(&r, &t).unwrap(), &p));
        for f in [pytorch3d::NdcFormat::Isotropic, pytorch3d::NdcFormat::NormImageBounds] {
            let (fl, pp) = pytorch3d::ndc_from_intrinsics(f, &k, w, h);
            let back = pytorch3d::intrinsics_from_ndc(f, fl, pp, w, h).unwrap();
            prop_assert!(close_k(&back, &k));
        }
    }

    #[test]
    fn colmap_round_trip(p in pose(), k in intrinsics()) {
        let (q, t) = colmap::to_colmap(&p);
        prop_assert!(q[0] >= 0.0);
        prop_assert!(close(&colmap::world_from_cam(q, t).unwrap(), &p));
        prop_assert!(close_k(&colmap::opencv_from_colmap(&colmap::colmap_from_opencv(&k)), &k));
        let c = colmap::colmap_from_opencv(&k);
        let back = colmap::pinhole_intrinsics("PINHOLE", &[c.fx, c.fy, c.cx, c.cy]).unwrap();
        prop_assert!(close_k(&back, &k));
    }

    #[test]
    fn waymo_round_trip(p in pose(), v in pose()) {
        let v2g: [f64; 16] = v.matrix4().transpose().as_slice().try_into().unwrap();
        let c2v = waymo::cam_to_vehicle(&p, &v2g).unwrap();
        let c2v: [f64; 16] = c2v.transpose().as_slice().try_into().unwrap();
        prop_assert!(close(&waymo::world_from_cam(&c2v, &v2g).unwrap(), &p));
    }

    #[test]
    fn trajectory_round_trip_and_interpolation(p in pose(), q in pose(), alpha in 0.0..1.0f64) {
        let (aa, t) = trajectory::to_axis_angle(&p);
        prop_assert!(close(&trajectory::world_from_cam(aa, t).unwrap(), &p));
        let line = format!("12.5 {:e} {:e} {:e} {:e} {:e} {:e}", aa[0], aa[1], aa[2], t[0], t[1], t[2]);
        let parsed = trajectory::parse_traj_line(&line).unwrap();
        prop_assert!(close(&parsed.world_from_cam, &p));
        // Interpolated rotation lies on the geodesic: angles to both ends add up.
        let m = trajectory::interpolate_pair(&p, &q, alpha);
        let (rp, rq, rm) = (p.isometry().rotation, q.isometry().rotation, m.isometry().rotation);
        let total = rp.angle_to(&rq);
        prop_assert!((rp.angle_to(&rm) + rm.angle_to(&rq) - total).abs() < 1e-9);
        prop_assert!((rp.angle_to(&rm) - alpha * total).abs() < 1e-9);
        let c = p.translation() * (1.0 - alpha) + q.translation() * alpha;
        prop_assert!((m.translation() - c).norm() < 1e-9);
    }

    #[test]
    fn re10k_round_trip(p in pose(), k in intrinsics(), w in 64usize..2000, h in 64usize..2000) {
        let n = re10k::normalised_intrinsics(&k, w, h);
        prop_assert!(close_k(&re10k::intrinsics(n, w, h).unwrap(), &k));
        let w2c = extrinsics::to_row_major_3x4(&p, PoseDirection::WorldToCam);
        let nums: Vec<String> = n.iter().chain([0.0, 0.0].iter()).chain(w2c.iter())
            .map(|v| format!("{v:e}")).collect();
        let f = re10k::parse_line(&format!("123 {}", nums.join(" "))).unwrap();
        prop_assert!(close(&f.world_from_cam().unwrap(), &p));
        prop_assert!(close_k(&f.intrinsics(w, h).unwrap(), &k));
    }

    #[test]
    fn mvsnet_round_trip(p in pose(), k in intrinsics()) {
        let e = extrinsics::to_matrix4(&p, PoseDirection::WorldToCam);
        let rows: Vec<String> = (0..4)
            .map(|i| (0..4).map(|j| format!("{:e}", e[(i, j)])).collect::<Vec<_>>().join(" "))
            .collect();
        let km = k.matrix();
        let krows: Vec<String> = (0..3)
            .map(|i| (0..3).map(|j| format!("{:e}", km[(i, j)])).collect::<Vec<_>>().join(" "))
            .collect();
        let text = format!("extrinsic\n{}\n\nintrinsic\n{}\n\n2.5 0.01\n", rows.join("\n"), krows.join("\n"));
        let c = mvsnet::parse_cam_txt(&text).unwrap();
        prop_assert!(close(&c.world_from_cam, &p));
        prop_assert!(close_k(&c.intrinsics, &k));
        prop_assert_eq!((c.depth_min, c.depth_interval, c.depth_num), (2.5, 0.01, None));
    }
}

proptest! {
    #[test]
    fn image_rotations_keep_projections(p in pose(), k in intrinsics(), w in 2usize..2000,
                                        h in 2usize..2000, i in 0usize..4) {
        use geloc_core::convert::rotate::ImageRotation;
        let r = [ImageRotation::None, ImageRotation::Ccw90, ImageRotation::Cw90, ImageRotation::Half][i];
        let x = p.apply(&nalgebra::Point3::new(0.3, -0.4, 5.0));
        let uv = k.project(&p.inverse().apply(&x)).unwrap();
        let (eu, ev) = r.map_pixel(uv.x, uv.y, w, h);
        let got = r.intrinsics(&k, w, h).project(&r.world_from_cam(&p).inverse().apply(&x)).unwrap();
        prop_assert!((got.x - eu).abs() < 1e-6 && (got.y - ev).abs() < 1e-6);
    }
}
