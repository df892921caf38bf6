//! Scattered views of a landmark (Habitat, BlendedMVS, MegaDepth): a composite building
//! on a large ground plane, cameras at independent random positions around it (wide
//! baselines, no temporal order) with per-frame focal length and principal-point jitter.

use std::f64::consts::TAU;

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{inside_any, near_any, object, random_texture, Built};
use crate::primitives::Shape;
use crate::rig::{intrinsics_from_hfov, look_at};
use crate::scene::View;
use crate::{SceneSpec, SynthError};

pub(super) fn build(
    spec: &SceneSpec,
    rc: &mut ChaCha8Rng,
    cc: &mut ChaCha8Rng,
) -> Result<Built, SynthError> {
    let mut objects = Vec::new();
    objects.push(object(
        Shape::quad(Point3::origin(), Vector3::x() * 30.0, Vector3::y() * 30.0),
        random_texture(rc, 1.0),
    ));
    // Landmark: base hall, tower, dome, columns.
    let base = Vector3::new(rc.gen_range(3.0..4.5), rc.gen_range(3.0..4.5), rc.gen_range(1.5..3.0));
    let yaw = rc.gen_range(0.0..TAU);
    objects.push(object(
        Shape::yawed_box(Point3::new(0.0, 0.0, base.z), base, yaw),
        random_texture(rc, 0.5),
    ));
    let tower = Vector3::new(base.x * 0.4, base.y * 0.4, rc.gen_range(1.5..3.0));
    let top = 2.0 * base.z;
    objects.push(object(
        Shape::yawed_box(Point3::new(0.0, 0.0, top + tower.z), tower, yaw),
        random_texture(rc, 0.3),
    ));
    let dome = tower.x.min(tower.y) * 1.1;
    objects.push(object(
        Shape::Sphere { center: Point3::new(0.0, 0.0, top + 2.0 * tower.z), radius: dome },
        random_texture(rc, 0.2),
    ));
    let (s, c) = yaw.sin_cos();
    for (cx, cy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let lx = cx * (base.x + 0.8);
        let ly = cy * (base.y + 0.8);
        let p = Point3::new(c * lx - s * ly, s * lx + c * ly, base.z * 1.2);
        objects.push(object(
            Shape::yawed_box(p, Vector3::new(0.3, 0.3, base.z * 1.2), yaw),
            random_texture(rc, 0.2),
        ));
    }
    // Scattered smaller things around the square.
    for _ in 0..rc.gen_range(6..12) {
        let a = rc.gen_range(0.0..TAU);
        let d = rc.gen_range(7.0..12.0);
        let sz = rc.gen_range(0.3..1.0);
        let p = Point3::new(d * a.cos(), d * a.sin(), sz);
        let shape = if rc.gen_bool(0.5) {
            Shape::Sphere { center: p, radius: sz }
        } else {
            Shape::yawed_box(p, Vector3::new(sz, sz * 0.7, sz), rc.gen_range(0.0..TAU))
        };
        objects.push(object(shape, random_texture(rc, 0.15)));
    }
    let light = Vector3::new(rc.gen_range(-1.0..1.0), rc.gen_range(-1.0..1.0), 1.2);

    let mut views = Vec::with_capacity(spec.frames);
    let (w, h) = (spec.width as f64, spec.height as f64);
    for i in 0..spec.frames {
        let mut eye = Point3::origin();
        for _ in 0..100 {
            let a = cc.gen_range(0.0..TAU);
            let d = cc.gen_range(13.0..24.0);
            eye = Point3::new(d * a.cos(), d * a.sin(), cc.gen_range(1.6..8.0));
            if !inside_any(&objects, &eye) && !near_any(&objects, &eye, 0.5) {
                break;
            }
        }
        let target = Point3::new(
            cc.gen_range(-0.6..0.6) * base.x,
            cc.gen_range(-0.6..0.6) * base.y,
            cc.gen_range(0.3..1.0) * (top + tower.z),
        );
        let hfov = cc.gen_range(40f64..70.0).to_radians();
        let k = intrinsics_from_hfov(
            spec.width,
            spec.height,
            hfov,
            cc.gen_range(-0.03..0.03) * w,
            cc.gen_range(-0.03..0.03) * h,
        );
        let roll = cc.gen_range(-4f64..4.0).to_radians();
        let world_from_cam = look_at(&eye, &target, &Vector3::z(), roll)?;
        views.push(View { intrinsics: k, world_from_cam, camera: "main", group: i });
    }
    Ok(Built { objects, light, views })
}
