//! Tests of [`super::remove_hidden_points`] and its passes against the dense reference.

use super::lanes::setup;
use super::pass2::{raster_masked, Mask};
use super::*;
use crate::formats::waymo_camera::{
    project_depth, project_points, raster, remove_hidden, surface_from_projection,
};
use crate::formats::waymo_lidar::RangeGrid;
use geloc_core::{Intrinsics, WorldFromCam};
use nalgebra::Point3;

/// splitmix64 in [0, 1).
pub(super) struct Rng(pub(super) u64);
impl Rng {
    pub(super) fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub(super) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// A random screen triangle `(u, v, 1/z)`: general, on integer (pixel-centre) coordinates
/// so edges run through pixel centres, degenerate (collinear or repeated corners),
/// off-screen, huge (in pixels, or coordinates near `f64::MAX`), or with a NaN or
/// infinite corner.
pub(super) fn triangle(r: &mut Rng, w: f64, h: f64) -> [[f64; 3]; 3] {
    let kind = (r.next() * 9.0) as usize;
    let corner = |r: &mut Rng| {
        let (u, v) = (r.range(-3.0, w + 3.0), r.range(-3.0, h + 3.0));
        [u, v, r.range(0.01, 2.0)]
    };
    let a = corner(r);
    let mut t = [a, a, a];
    let size = if kind == 4 { 200.0 } else { r.range(0.5, 9.0) };
    for c in &mut t[1..] {
        *c = [a[0] + r.range(-size, size), a[1] + r.range(-size, size), r.range(0.01, 2.0)];
    }
    match kind {
        1 => {
            for c in &mut t {
                c[0] = c[0].round();
                c[1] = c[1].round();
            }
        }
        2 => {
            // Collinear: the third corner on the line through the first two.
            let s = r.range(-1.0, 2.0);
            t[2][0] = t[0][0] + s * (t[1][0] - t[0][0]);
            t[2][1] = t[0][1] + s * (t[1][1] - t[0][1]);
        }
        3 => t[2] = t[1],
        5 => {
            for c in &mut t {
                c[0] += w + 20.0;
            }
        }
        6 => t[1][0] = f64::NAN,
        // Overflowing and infinite coordinates.
        7 => {
            for c in &mut t {
                c[1] = 1.7e308 - c[1];
            }
        }
        8 => t[2][1] = f64::NEG_INFINITY,
        _ => {}
    }
    t
}

#[test]
fn masked_raster_matches_the_plain_raster_at_masked_pixels() {
    let mut r = Rng(7);
    for (w, h) in [(64usize, 40usize), (100, 30), (130, 7), (5, 3)] {
        let words = w.div_ceil(64);
        let max_extent = (w.max(h) as f64 / 8.0).max(4.0);
        let mut drawn = 0;
        for round in 0..20 {
            let density = [0.05, 0.3, 1.0][round % 3];
            let mut bits = vec![0u64; words * h];
            for y in 0..h {
                for x in 0..w {
                    if r.next() < density {
                        bits[y * words + x / 64] |= 1 << (x % 64);
                    }
                }
            }
            let mask = Mask { bits: &bits, words, w };
            let (mut plain, mut fast) = (vec![0.0; w * h], vec![0.0; w * h]);
            for _ in 0..300 {
                let t = triangle(&mut r, w as f64, h as f64);
                raster(&mut plain, w, h, t, max_extent);
                raster_masked(&mut fast, &mask, h, t, max_extent);
            }
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    if bits[y * words + x / 64] >> (x % 64) & 1 == 1 {
                        // Bit for bit, a signed zero counting as 0 (both are "no surface").
                        let bits = |v: f64| if v == 0.0 { 0 } else { v.to_bits() };
                        assert_eq!(bits(plain[i]), bits(fast[i]), "{w}x{h} ({x}, {y})");
                        drawn += usize::from(plain[i] > 0.0);
                    } else {
                        assert_eq!(fast[i], 0.0, "unmasked pixel ({x}, {y}) written");
                    }
                }
            }
        }
        assert!(drawn > 20, "{w}x{h}: only {drawn} masked pixels covered");
    }
}

#[test]
fn triangle_bound_holds_for_every_drawn_value() {
    let mut r = Rng(5);
    let (w, h) = (48usize, 40usize);
    let max_extent = 12.0;
    let mut checked = 0;
    for n in 0..20000 {
        let mut t = triangle(&mut r, w as f64, h as f64);
        if n % 3 == 0 {
            // Nearly collinear: the third corner a hair off the line through the others.
            let s = r.range(-0.5, 1.5);
            t[2][0] = t[0][0] + s * (t[1][0] - t[0][0]);
            t[2][1] = t[0][1] + s * (t[1][1] - t[0][1]) + r.range(-1e-9, 1e-9);
        }
        let Some(tri) = setup(t, w, h, max_extent) else { continue };
        let mut buf = vec![0.0; w * h];
        raster(&mut buf, w, h, t, max_extent);
        let [x0, x1, y0, y1] = tri.bbox;
        for (i, &v) in buf.iter().enumerate() {
            let (x, y) = (i % w, i / w);
            assert!(v <= tri.bound, "{t:?}: {v} > bound {}", tri.bound);
            if v > 0.0 {
                assert!((x0..=x1).contains(&x) && (y0..=y1).contains(&y), "outside the box");
                checked += 1;
            }
        }
    }
    assert!(checked > 10000, "{checked}");
}

/// A random lidar sweep in front of an identity camera: a bumpy wall with holes, some
/// returns pushed far back (depth discontinuities) or behind the camera, and a nearer
/// occluding patch; plus extra points, so some depths are hidden and some not.
fn scene(r: &mut Rng, gh: usize, gw: usize) -> (LidarPoints, Vec<Point3<f64>>) {
    let mut points = Vec::new();
    let mut cells = Vec::new();
    for i in 0..gh {
        for j in 0..gw {
            let (s, t) = (j as f64 / gw as f64 - 0.5, i as f64 / gh as f64 - 0.5);
            let mut z = 6.0 + 0.4 * (7.0 * s).sin() + r.range(-0.05, 0.05);
            if (0.1..0.3).contains(&s) && (-0.2..0.1).contains(&t) {
                z = 3.0;
            }
            match (r.next() * 20.0) as usize {
                0 => {
                    cells.push(None);
                    continue;
                }
                1 => z = 15.0,
                2 => z = -1.0,
                _ => {}
            }
            let p = Point3::new(s * 1.6 * z.abs(), t * 1.2 * z.abs(), z);
            cells.push(Some((points.len() as u32, p.coords.norm() as f32)));
            points.push(p);
        }
    }
    let grid = RangeGrid { height: gh, width: gw, cells };
    let mut extra = points.clone();
    for _ in 0..gh * gw {
        let z = r.range(0.05, 20.0);
        extra.push(Point3::new(r.range(-0.8, 0.8) * z, r.range(-0.6, 0.6) * z, z));
    }
    (LidarPoints { points, lasers_used: 1, with_pixel_pose: 0, grids: vec![grid] }, extra)
}

#[test]
fn fast_removal_equals_the_dense_reference() {
    let mut r = Rng(11);
    let mut scratch = HiddenScratch::default();
    let pose = WorldFromCam::identity();
    let mut total_removed = 0;
    for (n, (w, h)) in [(96, 64), (64, 48), (130, 70), (40, 30), (96, 64)].into_iter().enumerate() {
        let k =
            Intrinsics::new(w as f64 * 0.6, w as f64 * 0.6, w as f64 / 2.0 - 0.5, h as f64 / 2.0)
                .unwrap();
        let (lidar, extra) = scene(&mut r, 10 + 4 * n, 30 + 7 * n);
        let proj = project_points(&lidar.points, &pose, &k, w, h);
        let (depth, filled) = project_depth(&extra, &pose, &k, w, h);
        assert!(filled > 0);
        let mut plain = depth.clone();
        let removed = remove_hidden(&mut plain, &surface_from_projection(&lidar, &proj));
        let mut fast = depth.clone();
        assert_eq!(remove_hidden_points(&mut fast, &lidar, &proj, &mut scratch), removed);
        let bits = |d: &DepthMap| d.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fast), bits(&plain), "{w}x{h}");
        total_removed += removed;
        // A projection of another size removes nothing.
        let other = project_points(&lidar.points, &pose, &k, w + 1, h);
        assert_eq!(remove_hidden_points(&mut fast.clone(), &lidar, &other, &mut scratch), 0);
    }
    assert!(total_removed > 10, "the scenes hide too few points: {total_removed}");
}
