//! Stereo pairs among floating objects (StaticThings3D): randomly rotated boxes and spheres
//! in front of a textured back wall above a floor. Pair `k` is frames `2k` (left) and
//! `2k + 1` (right); both share rotation and intrinsics, and the right camera sits
//! [`STEREO_BASELINE`] metres along the left camera's x axis (a rectified pair).

use geloc_core::WorldFromCam;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{near_any, object, random_texture, Built};
use crate::primitives::Shape;
use crate::rig::{intrinsics_from_hfov, look_at, STEREO_BASELINE};
use crate::scene::View;
use crate::{SceneSpec, SynthError};

pub(super) fn build(
    spec: &SceneSpec,
    rc: &mut ChaCha8Rng,
    cc: &mut ChaCha8Rng,
) -> Result<Built, SynthError> {
    let mut objects = Vec::new();
    let wall_x = rc.gen_range(18.0..24.0);
    objects.push(object(
        Shape::quad(Point3::new(wall_x, 0.0, 0.0), Vector3::y() * 40.0, Vector3::z() * 25.0),
        random_texture(rc, 1.5),
    ));
    objects.push(object(
        Shape::quad(
            Point3::new(wall_x / 2.0, 0.0, -4.0),
            Vector3::x() * (wall_x / 2.0 + 4.0),
            Vector3::y() * 40.0,
        ),
        random_texture(rc, 0.8),
    ));
    for _ in 0..rc.gen_range(20..30) {
        let x = rc.gen_range(4.0..14.0);
        let p = Point3::new(x, rc.gen_range(-0.5..0.5) * x, rc.gen_range(-0.35..0.35) * x);
        let sz = rc.gen_range(0.3..1.2);
        let shape = if rc.gen_bool(0.4) {
            Shape::Sphere { center: p, radius: sz }
        } else {
            let rot = Rotation3::from_euler_angles(
                rc.gen_range(-3.2..3.2),
                rc.gen_range(-1.5..1.5),
                rc.gen_range(-3.2..3.2),
            );
            let half = Vector3::new(sz, sz * rc.gen_range(0.3..1.0), sz * rc.gen_range(0.3..1.0));
            Shape::Cuboid { center: p, rotation: *rot.matrix(), half }
        };
        objects.push(object(shape, random_texture(rc, 0.15 * sz)));
    }
    let light = Vector3::new(-1.0, rc.gen_range(-0.5..0.5), 1.0);

    let k = intrinsics_from_hfov(
        spec.width,
        spec.height,
        cc.gen_range(55f64..65.0).to_radians(),
        0.0,
        0.0,
    );
    let mut views = Vec::with_capacity(spec.frames);
    for pair in 0..spec.frames / 2 {
        let mut eye = Point3::origin();
        for _ in 0..100 {
            eye = Point3::new(
                cc.gen_range(-0.5..0.5),
                cc.gen_range(-0.5..0.5),
                cc.gen_range(-0.3..0.3),
            );
            if !near_any(&objects, &eye, 0.5) {
                break;
            }
        }
        let yaw = cc.gen_range(-12f64..12.0).to_radians();
        let pitch = cc.gen_range(-8f64..8.0).to_radians();
        let dir = Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
        let roll = cc.gen_range(-3f64..3.0).to_radians();
        let left = look_at(&eye, &(eye + dir), &Vector3::z(), roll)?;
        let right_eye = eye + left.rotation().column(0) * STEREO_BASELINE;
        let right = WorldFromCam::from_isometry(Isometry3::from_parts(
            Translation3::from(right_eye.coords),
            left.isometry().rotation,
        ));
        views.push(View { intrinsics: k, world_from_cam: left, camera: "left", group: pair });
        views.push(View { intrinsics: k, world_from_cam: right, camera: "right", group: pair });
    }
    Ok(Built { objects, light, views })
}
