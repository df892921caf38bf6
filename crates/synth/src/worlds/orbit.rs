//! Object-centric orbit (CO3D, WildRGB-D): a few objects on a bounded ground plane, one
//! camera circling them at varying radius and elevation, always aimed at the central object.

use std::f64::consts::{PI, TAU};

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{frac, object, random_texture, Built};
use crate::primitives::Shape;
use crate::rig::{intrinsics_from_hfov, look_at};
use crate::scene::View;
use crate::texture::{Pattern, Texture};
use crate::{SceneSpec, SynthError};

pub(super) fn build(
    spec: &SceneSpec,
    rc: &mut ChaCha8Rng,
    cc: &mut ChaCha8Rng,
) -> Result<Built, SynthError> {
    let mut objects = Vec::new();
    let ground_tex = Texture {
        pattern: Pattern::Checker { cell: rc.gen_range(0.2..0.45) },
        a: super::random_color(rc, (0.1, 0.4), (0.6, 0.9)),
        b: super::random_color(rc, (0.1, 0.4), (0.2, 0.4)),
        grain_seed: rc.gen(),
    };
    objects.push(object(
        Shape::quad(Point3::origin(), Vector3::x() * 6.0, Vector3::y() * 6.0),
        ground_tex,
    ));
    // Central object: a box with a sphere on top.
    let half =
        Vector3::new(rc.gen_range(0.2..0.45), rc.gen_range(0.2..0.45), rc.gen_range(0.15..0.4));
    let yaw = rc.gen_range(0.0..TAU);
    objects.push(object(
        Shape::yawed_box(Point3::new(0.0, 0.0, half.z), half, yaw),
        random_texture(rc, 0.08),
    ));
    let r = rc.gen_range(0.12..0.25);
    objects.push(object(
        Shape::Sphere { center: Point3::new(0.0, 0.0, 2.0 * half.z + r), radius: r },
        random_texture(rc, 0.05),
    ));
    let center_height = half.z + r * 0.5;
    // Props around it.
    for _ in 0..rc.gen_range(2..=4) {
        let a = rc.gen_range(0.0..TAU);
        let d = rc.gen_range(0.8..1.5);
        let s = rc.gen_range(0.08..0.22);
        let c = Point3::new(d * a.cos(), d * a.sin(), 0.0);
        let shape = if rc.gen_bool(0.5) {
            Shape::Sphere { center: c + Vector3::z() * s, radius: s }
        } else {
            let h = Vector3::new(s, s * rc.gen_range(0.5..1.5), s * rc.gen_range(0.5..1.5));
            Shape::yawed_box(c + Vector3::z() * h.z, h, rc.gen_range(0.0..TAU))
        };
        objects.push(object(shape, random_texture(rc, 0.05)));
    }
    let light = Vector3::new(rc.gen_range(-1.0..1.0), rc.gen_range(-1.0..1.0), 1.5);

    let hfov = cc.gen_range(48f64..60.0).to_radians();
    let k = intrinsics_from_hfov(spec.width, spec.height, hfov, 0.0, 0.0);
    let az0 = cc.gen_range(0.0..TAU);
    let radius0 = cc.gen_range(2.2..3.0);
    let elev0 = cc.gen_range(18f64..32.0).to_radians();
    let phase = cc.gen_range(0.0..TAU);
    let mut views = Vec::with_capacity(spec.frames);
    for i in 0..spec.frames {
        let t = frac(i, spec.frames);
        let az = az0
            + TAU * t * (spec.frames as f64 - 1.0) / spec.frames as f64
            + cc.gen_range(-0.03..0.03);
        let elev = elev0 + 8f64.to_radians() * (2.0 * PI * t + phase).sin();
        let radius = radius0 * (1.0 + 0.1 * (4.0 * PI * t + phase).sin());
        let eye = Point3::new(
            radius * elev.cos() * az.cos(),
            radius * elev.cos() * az.sin(),
            radius * elev.sin() + center_height,
        );
        let target = Point3::new(
            cc.gen_range(-0.05..0.05),
            cc.gen_range(-0.05..0.05),
            center_height + cc.gen_range(-0.05..0.05),
        );
        let roll = cc.gen_range(-3f64..3.0).to_radians();
        let world_from_cam = look_at(&eye, &target, &Vector3::z(), roll)?;
        views.push(View { intrinsics: k, world_from_cam, camera: "main", group: i });
    }
    Ok(Built { objects, light, views })
}
