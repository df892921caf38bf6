//! Property: forming correspondences with a pose and solving PnP on them returns that pose.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use geloc_core::{Cam2FromCam1, DepthMap, Intrinsics};
use geloc_corr3d2d::{
    project_to_view2, solve, unproject_grid, PnpInput, PnpOutcome, Pose, RansacConfig,
    UnprojectConfig,
};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

/// A 256 x 192 depth map: a tilted plane with bumps (or exactly planar when `bumps` is 0).
fn depth_map(z0: f64, tilt: f64, bumps: f64) -> DepthMap {
    let (w, h) = (256usize, 192usize);
    let data = (0..w * h)
        .map(|i| {
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            (z0 + tilt * (u - 128.0) / 128.0 + bumps * (u / 23.0).sin() * (v / 17.0).cos()) as f32
        })
        .collect();
    DepthMap::from_f32(w, h, data).unwrap().0
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
    #[test]
    fn correspondences_from_a_pose_give_that_pose_back(
        rx in -0.25f64..0.25, ry in -0.25f64..0.25, rz in -0.25f64..0.25,
        tx in -0.8f64..0.8, ty in -0.5f64..0.5, tz in -0.8f64..0.8,
        z0 in 4.0f64..10.0, tilt in -1.5f64..1.5, bumps in prop_oneof![Just(0.0), 0.2f64..1.0],
        paper in any::<bool>(), seed in any::<u64>(),
    ) {
        let k1 = Intrinsics::new(220.0, 220.0, 127.5, 95.5).unwrap();
        let k2 = Intrinsics::new(250.0, 245.0, 130.0, 93.0).unwrap();
        let r = Rotation3::from_scaled_axis(Vector3::new(rx, ry, rz));
        let t = Vector3::new(tx, ty, tz);
        let pose = Cam2FromCam1::from_rt(r.matrix(), &t).unwrap();
        let d = depth_map(z0, tilt, bumps);
        let g = unproject_grid(&d, &k1, &UnprojectConfig::default()).unwrap();
        let proj = project_to_view2(&g, &pose, &k2, 256, 192).unwrap();
        let (mut pts, mut px) = (Vec::new(), Vec::new());
        for i in 0..g.points.len() {
            if proj.valid[i] {
                pts.push(g.points[i]);
                px.push(proj.pixels[i]);
            }
        }
        prop_assume!(pts.len() > 60);
        let w = vec![1.0 / pts.len() as f64; pts.len()];
        let cfg = if paper { RansacConfig::paper() } else { RansacConfig::robust() };
        let inp = PnpInput { points: &pts, pixels: &px, weights: &w, k: k2, prior: None };
        let PnpOutcome::Solved(sol) = solve(&inp, &cfg, seed).unwrap() else {
            panic!("not solved");
        };
        let est = Pose::from_cam2_from_cam1(&sol.pose);
        let gt = Pose::from_cam2_from_cam1(&pose);
        prop_assert!(est.rotation_angle_to(&gt) < 1e-6, "rot {}", est.rotation_angle_to(&gt));
        prop_assert!((est.t - gt.t).norm() < 1e-5, "t {}", (est.t - gt.t).norm());
        prop_assert_eq!(sol.num_inliers, pts.len());
    }
}
