//! Per-rig scene content and camera paths (one submodule per family) and shared helpers.
//!
//! Every builder is a pure function of the spec and the two random streams it is handed,
//! and places cameras so that they look at scene content (targets are points on or inside
//! objects) and never sit inside a solid. World frames are z-up, metres.

mod drive;
mod indoor;
mod orbit;
mod scattered;
mod stereo;

use std::f64::consts::PI;

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::primitives::Shape;
use crate::scene::{SceneObject, View};
use crate::texture::{Pattern, Rgb, Texture};
use crate::{Rig, SceneSpec, SynthError};

/// What a builder returns.
pub(crate) struct Built {
    pub objects: Vec<SceneObject>,
    /// Direction towards the light (any length).
    pub light: Vector3<f64>,
    pub views: Vec<View>,
}

/// Build content and cameras for `spec.rig`.
pub(crate) fn build(
    spec: &SceneSpec,
    content: &mut ChaCha8Rng,
    cameras: &mut ChaCha8Rng,
) -> Result<Built, SynthError> {
    match spec.rig {
        Rig::Orbit => orbit::build(spec, content, cameras),
        Rig::Indoor => indoor::build_room(spec, content, cameras),
        Rig::Walk => indoor::build_hallway(spec, content, cameras),
        Rig::Drive => drive::build(spec, content, cameras),
        Rig::Scattered => scattered::build(spec, content, cameras),
        Rig::Stereo => stereo::build(spec, content, cameras),
    }
}

/// Number of depth holes per scene when holes are enabled.
pub(crate) fn hole_count(rig: Rig) -> usize {
    match rig {
        Rig::Indoor => 6,
        Rig::Stereo => 0,
        Rig::Orbit | Rig::Drive | Rig::Scattered | Rig::Walk => 4,
    }
}

/// Fraction `i / (n - 1)` in [0, 1] (0 for a single frame).
pub(crate) fn frac(i: usize, n: usize) -> f64 {
    if n <= 1 {
        0.0
    } else {
        i as f64 / (n - 1) as f64
    }
}

/// A saturated-ish random colour.
pub(crate) fn random_color(rng: &mut ChaCha8Rng, sat: (f64, f64), val: (f64, f64)) -> Rgb {
    hsv(rng.gen_range(0.0..1.0), rng.gen_range(sat.0..sat.1), rng.gen_range(val.0..val.1))
}

fn hsv(h: f64, s: f64, v: f64) -> Rgb {
    let h6 = (h * 6.0).rem_euclid(6.0);
    let c = v * s;
    let x = c * (1.0 - ((h6 % 2.0) - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

/// A random two-colour texture whose feature size is about `scale` metres.
pub(crate) fn random_texture(rng: &mut ChaCha8Rng, scale: f64) -> Texture {
    let a = random_color(rng, (0.3, 0.9), (0.5, 0.95));
    let b = random_color(rng, (0.2, 0.8), (0.1, 0.45));
    let pattern = match rng.gen_range(0..3u32) {
        0 => Pattern::Checker { cell: scale * rng.gen_range(0.6..1.4) },
        1 => Pattern::Stripes {
            period: scale * rng.gen_range(0.6..1.4),
            angle: rng.gen_range(0.0..PI),
        },
        _ => Pattern::Noise { cell: scale * rng.gen_range(1.0..2.5), seed: rng.gen() },
    };
    Texture { pattern, a, b, grain_seed: rng.gen() }
}

/// A textured object.
pub(crate) fn object(shape: Shape, texture: Texture) -> SceneObject {
    SceneObject { shape, texture }
}

/// The six faces of the closed room `[-hx, hx] x [-hy, hy] x [0, hz]` (floor at z = 0),
/// each with its own random texture.
pub(crate) fn room(rng: &mut ChaCha8Rng, hx: f64, hy: f64, hz: f64) -> Vec<SceneObject> {
    let mid = hz / 2.0;
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    let faces = [
        (Point3::new(0.0, 0.0, 0.0), x * hx, y * hy, 0.4),
        (Point3::new(0.0, 0.0, hz), x * hx, y * hy, 0.8),
        (Point3::new(hx, 0.0, mid), y * hy, z * mid, 0.5),
        (Point3::new(-hx, 0.0, mid), y * hy, z * mid, 0.5),
        (Point3::new(0.0, hy, mid), x * hx, z * mid, 0.5),
        (Point3::new(0.0, -hy, mid), x * hx, z * mid, 0.5),
    ];
    faces
        .into_iter()
        .map(|(o, u, v, s)| object(Shape::quad(o, u, v), random_texture(rng, s)))
        .collect()
}

/// Whether `p` lies inside any solid object.
pub(crate) fn inside_any(objects: &[SceneObject], p: &Point3<f64>) -> bool {
    objects.iter().any(|o| o.shape.contains(p))
}

/// Whether any solid object comes within `margin` of `p`.
pub(crate) fn near_any(objects: &[SceneObject], p: &Point3<f64>, margin: f64) -> bool {
    objects.iter().any(|o| {
        !matches!(o.shape, Shape::Quad { .. })
            && (o.shape.contains(p) || o.shape.surface_distance(p) < margin)
    })
}
