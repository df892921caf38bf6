//! Indoor scenes: a furnished room walked around hand-held (ScanNet++, ARKitScenes) and a
//! hallway walked straight through (RealEstate10K). Furniture keeps clear of the camera path.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{frac, near_any, object, random_texture, room, Built};
use crate::primitives::Shape;
use crate::rig::{intrinsics_from_hfov, look_at};
use crate::scene::{SceneObject, View};
use crate::{SceneSpec, SynthError};

/// Room walk: camera on 3/4 of an ellipse at 30 % of the room's half extents, looking
/// along the path with a slow side-to-side sway and downward pitch.
pub(super) fn build_room(
    spec: &SceneSpec,
    rc: &mut ChaCha8Rng,
    cc: &mut ChaCha8Rng,
) -> Result<Built, SynthError> {
    let (hx, hy, hz) = (rc.gen_range(2.5..4.0), rc.gen_range(2.0..3.0), rc.gen_range(2.6..3.0));
    let mut objects = room(rc, hx, hy, hz);
    let keep_out = (0.3 * hx + 0.6, 0.3 * hy + 0.6);
    let mut placed = 0;
    for _ in 0..200 {
        if placed == 8 {
            break;
        }
        let half: Vector3<f64> =
            Vector3::new(rc.gen_range(0.2..0.6), rc.gen_range(0.2..0.6), rc.gen_range(0.2..0.5));
        let reach = half.x.hypot(half.y);
        if reach >= hx.min(hy) - 0.05 {
            continue;
        }
        let x = rc.gen_range(-(hx - reach)..(hx - reach));
        let y = rc.gen_range(-(hy - reach)..(hy - reach));
        if x.abs() < keep_out.0 + reach && y.abs() < keep_out.1 + reach {
            continue;
        }
        let c = Point3::new(x, y, half.z);
        let shape = Shape::yawed_box(c, half, rc.gen_range(0.0..TAU));
        if overlaps(&objects, &shape) {
            continue;
        }
        objects.push(object(shape, random_texture(rc, 0.1)));
        // Sometimes a ball on top.
        if rc.gen_bool(0.4) {
            let r = rc.gen_range(0.08f64..0.18).min(half.x.min(half.y));
            objects.push(object(
                Shape::Sphere { center: Point3::new(x, y, 2.0 * half.z + r), radius: r },
                random_texture(rc, 0.04),
            ));
        }
        placed += 1;
    }
    let light = Vector3::new(rc.gen_range(-0.5..0.5), rc.gen_range(-0.5..0.5), 1.0);

    let k = intrinsics_from_hfov(
        spec.width,
        spec.height,
        cc.gen_range(58f64..70.0).to_radians(),
        0.0,
        0.0,
    );
    let (a, b) = (0.3 * hx, 0.3 * hy);
    let height = cc.gen_range(1.3..1.6);
    let phi0 = cc.gen_range(0.0..TAU);
    let sway_phase = cc.gen_range(0.0..TAU);
    let mut views = Vec::with_capacity(spec.frames);
    for i in 0..spec.frames {
        let t = frac(i, spec.frames);
        let phi = phi0 + 1.5 * PI * t;
        let eye = Point3::new(a * phi.cos(), b * phi.sin(), height + 0.05 * (5.0 * phi).sin());
        let yaw = phi + FRAC_PI_2 + 0.9 * (2.0 * PI * t * 2.0 + sway_phase).sin();
        let pitch =
            -(17f64 + 7.0 * (2.0 * PI * t * 3.0).sin()).to_radians() + cc.gen_range(-0.02..0.02);
        let dir = Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
        let roll = cc.gen_range(-4f64..4.0).to_radians();
        let world_from_cam = look_at(&eye, &(eye + dir), &Vector3::z(), roll)?;
        views.push(View { intrinsics: k, world_from_cam, camera: "main", group: i });
    }
    Ok(Built { objects, light, views })
}

/// Hallway walk-through: camera moves forward along +x with a small sway, looking ahead.
pub(super) fn build_hallway(
    spec: &SceneSpec,
    rc: &mut ChaCha8Rng,
    cc: &mut ChaCha8Rng,
) -> Result<Built, SynthError> {
    let (hx, hy, hz) = (rc.gen_range(8.0..12.0), rc.gen_range(1.5..2.2), rc.gen_range(2.5..2.9));
    let mut objects = room(rc, hx, hy, hz);
    // Wall-aligned cabinets and boxes along both walls.
    let mut x = -hx + rc.gen_range(0.3..1.5);
    while x < hx - 1.0 {
        let half = Vector3::new(
            rc.gen_range(0.3..0.8),
            rc.gen_range(0.2..(0.5 * (hy - 0.6))),
            rc.gen_range(0.3..1.0),
        );
        let side = if rc.gen_bool(0.5) { 1.0 } else { -1.0 };
        let c = Point3::new(x + half.x, side * (hy - half.y - 0.01), half.z);
        let shape = Shape::yawed_box(c, half, 0.0);
        if !overlaps(&objects, &shape) {
            objects.push(object(shape, random_texture(rc, 0.12)));
        }
        x += 2.0 * half.x + rc.gen_range(0.3..2.0);
    }
    // A door-frame-like pair of pillars halfway.
    for side in [-1.0, 1.0] {
        let c = Point3::new(rc.gen_range(-1.0..1.0), side * (hy - 0.15), hz / 2.0);
        let shape = Shape::yawed_box(c, Vector3::new(0.15, 0.14, hz / 2.0 - 0.01), 0.0);
        if !overlaps(&objects, &shape) {
            objects.push(object(shape, random_texture(rc, 0.1)));
        }
    }
    let light = Vector3::new(0.3, rc.gen_range(-0.5..0.5), 1.0);

    let k = intrinsics_from_hfov(
        spec.width,
        spec.height,
        cc.gen_range(55f64..65.0).to_radians(),
        0.0,
        0.0,
    );
    let (x0, x1) = (-0.85 * hx, 0.3 * hx);
    let height = cc.gen_range(1.4..1.7);
    let phase = cc.gen_range(0.0..TAU);
    let mut views = Vec::with_capacity(spec.frames);
    for i in 0..spec.frames {
        let t = frac(i, spec.frames);
        let mut eye = Point3::new(x0 + (x1 - x0) * t, 0.25 * (TAU * t + phase).sin(), height);
        if near_any(&objects, &eye, 0.2) {
            eye.y = 0.0;
        }
        let yaw = 0.2 * (TAU * t * 1.5 + phase).sin() + cc.gen_range(-0.02..0.02);
        let pitch = -(4f64).to_radians() + cc.gen_range(-0.02..0.02);
        let dir = Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
        let world_from_cam = look_at(&eye, &(eye + dir), &Vector3::z(), cc.gen_range(-0.03..0.03))?;
        views.push(View { intrinsics: k, world_from_cam, camera: "main", group: i });
    }
    Ok(Built { objects, light, views })
}

/// Whether a new solid's bounding sphere overlaps any existing solid's bounding sphere.
fn overlaps(objects: &[SceneObject], shape: &Shape) -> bool {
    let (c, r) = shape.bounding_sphere();
    objects.iter().any(|o| {
        !matches!(o.shape, Shape::Quad { .. }) && {
            let (c2, r2) = o.shape.bounding_sphere();
            (c - c2).norm() < r + r2
        }
    })
}
