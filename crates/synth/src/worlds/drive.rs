//! Outdoor drive (Waymo): a street along world +x lined with buildings, trees and parked cars;
//! a car drives in the right lane with five roof cameras (front, front-left, front-right,
//! side-left, side-right) at distinct mount points (`OFFSETS`). Frame `i` is camera
//! `i % 5` at time step `i / 5`; the car moves 1.0-1.5 m per step.
//!
//! Far street ends are visible, so some depths exceed 65.535 m (the 16-bit millimetre PNG
//! limit) and the sky is visible above the buildings.

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{object, random_color, random_texture, Built};
use crate::primitives::Shape;
use crate::rig::{intrinsics_from_hfov, look_at, DRIVE_CAMERAS};
use crate::scene::View;
use crate::texture::{Pattern, Texture};
use crate::{SceneSpec, SynthError};

/// Half width of the road, metres.
const ROAD_HALF: f64 = 4.0;
/// Camera yaw offsets (radians, left = +) and horizontal fields of view (degrees).
const MOUNTS: [(f64, f64); 5] =
    [(0.0, 50.0), (0.785, 50.0), (-0.785, 50.0), (1.571, 60.0), (-1.571, 60.0)];
/// Camera centres in the car frame (x forward, y left, z up; metres): five distinct mounts
/// around the roof front, as Waymo's cameras have distinct extrinsic translations, so every
/// two cameras of one time step have a baseline (0.35 m to 1.25 m).
const OFFSETS: [Vector3<f64>; 5] = [
    Vector3::new(1.5, 0.0, 2.0),
    Vector3::new(1.35, 0.35, 2.0),
    Vector3::new(1.35, -0.35, 2.0),
    Vector3::new(1.0, 0.9, 2.0),
    Vector3::new(1.0, -0.9, 2.0),
];

pub(super) fn build(
    spec: &SceneSpec,
    rc: &mut ChaCha8Rng,
    cc: &mut ChaCha8Rng,
) -> Result<Built, SynthError> {
    let steps = spec.frames.div_ceil(5);
    let speed = cc.gen_range(1.0..1.5);
    let (x_start, x_end) = (0.0, speed * steps as f64);
    let (lo, hi) = (x_start - 30.0, x_end + 70.0);
    let mid = (lo + hi) / 2.0;
    let mut objects = Vec::new();
    let ground = Texture {
        pattern: Pattern::Noise { cell: 2.0, seed: rc.gen() },
        a: random_color(rc, (0.2, 0.5), (0.4, 0.6)),
        b: random_color(rc, (0.2, 0.5), (0.15, 0.3)),
        grain_seed: rc.gen(),
    };
    objects.push(object(
        Shape::quad(
            Point3::new(mid, 0.0, 0.0),
            Vector3::x() * ((hi - lo) / 2.0 + 60.0),
            Vector3::y() * 60.0,
        ),
        ground,
    ));
    let road = Texture {
        pattern: Pattern::Stripes {
            period: rc.gen_range(0.8..1.6),
            angle: std::f64::consts::FRAC_PI_2,
        },
        a: [0.32, 0.32, 0.34],
        b: [0.18, 0.18, 0.2],
        grain_seed: rc.gen(),
    };
    objects.push(object(
        Shape::quad(
            Point3::new(mid, 0.0, 0.01),
            Vector3::x() * ((hi - lo) / 2.0),
            Vector3::y() * ROAD_HALF,
        ),
        road,
    ));
    for side in [-1.0, 1.0] {
        // Buildings.
        let mut x = lo;
        while x < hi {
            let half = Vector3::new(
                rc.gen_range(3.0..7.0),
                rc.gen_range(3.0..6.0),
                rc.gen_range(2.5..9.0),
            );
            let y = side * (ROAD_HALF + 3.0 + half.y);
            let c = Point3::new(x + half.x, y, half.z);
            objects.push(object(
                Shape::yawed_box(c, half, rc.gen_range(-0.05..0.05)),
                random_texture(rc, 0.8),
            ));
            x += 2.0 * half.x + rc.gen_range(0.0..4.0);
        }
        // Trees: trunk + crown.
        let mut x = lo + rc.gen_range(0.0..10.0);
        while x < hi {
            let (y, h) = (side * (ROAD_HALF + 1.5), rc.gen_range(2.5..3.5));
            let trunk = Shape::yawed_box(
                Point3::new(x, y, h / 2.0),
                Vector3::new(0.15, 0.15, h / 2.0),
                0.0,
            );
            objects.push(object(trunk, random_texture(rc, 0.2)));
            let r = rc.gen_range(0.9..1.4);
            objects.push(object(
                Shape::Sphere { center: Point3::new(x, y, h + r * 0.7), radius: r },
                random_texture(rc, 0.3),
            ));
            x += rc.gen_range(10.0..20.0);
        }
        // Parked cars along the far (left) kerb; the ego car drives in the right lane.
        let mut x = lo + rc.gen_range(0.0..8.0);
        while side > 0.0 && x < hi {
            let half = Vector3::new(2.1, 0.9, 0.7);
            let c = Point3::new(x, ROAD_HALF - 1.0, half.z + 0.01);
            objects.push(object(
                Shape::yawed_box(c, half, rc.gen_range(-0.05..0.05)),
                random_texture(rc, 0.3),
            ));
            x += rc.gen_range(8.0..25.0);
        }
    }
    let light = Vector3::new(rc.gen_range(-1.0..1.0), rc.gen_range(-1.0..1.0), 1.5);

    let lane_y = -ROAD_HALF / 2.0;
    let mut views = Vec::with_capacity(spec.frames);
    let intrinsics = MOUNTS
        .map(|(_, fov)| intrinsics_from_hfov(spec.width, spec.height, fov.to_radians(), 0.0, 0.0));
    for i in 0..spec.frames {
        let (step, cam) = (i / 5, i % 5);
        let s = step as f64;
        let car = Point3::new(x_start + speed * s, lane_y + 0.2 * (0.15 * s).sin(), 0.0);
        let car_yaw = 0.03 * (0.15 * s).cos();
        let (mount_yaw, _) = MOUNTS[cam];
        let offset = OFFSETS[cam];
        let (sy, cy) = car_yaw.sin_cos();
        let eye = car
            + Vector3::new(cy * offset.x - sy * offset.y, sy * offset.x + cy * offset.y, offset.z);
        let yaw = car_yaw + mount_yaw;
        let pitch = -(3f64).to_radians();
        let dir = Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
        let world_from_cam = look_at(&eye, &(eye + dir), &Vector3::z(), 0.0)?;
        views.push(View {
            intrinsics: intrinsics[cam],
            world_from_cam,
            camera: DRIVE_CAMERAS[cam],
            group: step,
        });
    }
    Ok(Built { objects, light, views })
}
