//! Times `geloc_ingest::raster::render_depth` on a ScanNet++-sized problem, rendered into a
//! 1752 x 1168 pinhole camera (the DSLR `resized_images` size) from inside an 8 x 3 x 6 m
//! room, one of two meshes of about `tris` triangles:
//!
//! * `soup`: random triangles of about 10 cm scattered through the room (every one in the
//!   frustum is drawn over many others: a rasterising load, heavy overdraw);
//! * `room`: the room's six walls as one surface tessellated into a regular grid (a scan
//!   mesh's shape: one surface layer, most of it outside any one view's frustum).
//!
//! `cargo run -p geloc-ingest --example raster_bench [--release] -- [tris] [frames] [soup|room]`
//! (defaults 500000, 3, soup; one thread with `RAYON_NUM_THREADS=1`)

use std::time::Instant;

use geloc_core::{Intrinsics, WorldFromCam};
use geloc_ingest::raster::{render_depth_with, RasterCamera, RasterScratch};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let tris = args.first().copied().unwrap_or(500_000);
    let frames = args.get(1).copied().unwrap_or(3);
    let room = std::env::args().any(|a| a == "room");
    let (verts, faces) = if room { room_mesh(tris) } else { soup(tris) };
    let k = Intrinsics::new(1150.0, 1150.0, 875.5, 583.5).unwrap_or(Intrinsics {
        fx: 1150.0,
        fy: 1150.0,
        cx: 875.5,
        cy: 583.5,
    });
    let cam = RasterCamera {
        intrinsics: k,
        world_from_cam: WorldFromCam::identity(),
        width: 1752,
        height: 1168,
        znear: 0.05,
        zfar: 20.0,
    };
    // One scratch for every frame, as ingest keeps one per scene.
    let mut scratch = RasterScratch::default();
    let mut checksum = 0.0f64;
    let t0 = Instant::now();
    for _ in 0..frames {
        match render_depth_with(&verts, &faces, &cam, &mut scratch) {
            Ok(d) => checksum += d.iter().map(|&z| f64::from(z)).sum::<f64>(),
            Err(e) => {
                eprintln!("render failed: {e}");
                return;
            }
        }
    }
    let dt = t0.elapsed().as_secs_f64() / frames as f64;
    println!(
        "render_depth: {} triangles ({}), 1752x1168, {} threads: {:.1} ms/frame (checksum \
         {checksum:.3})",
        faces.len(),
        if room { "room" } else { "soup" },
        rayon::current_num_threads(),
        dt * 1e3
    );
}

/// Deterministic pseudo-random triangles (xorshift) in an 8 x 3 x 6 m room around the camera.
fn soup(tris: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let mut s = 0x2545_f491_4f6c_dd1d_u64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut verts = Vec::with_capacity(3 * tris);
    let mut faces = Vec::with_capacity(tris);
    for i in 0..tris as u32 {
        let c = [rnd() * 8.0 - 4.0, rnd() * 3.0 - 1.5, rnd() * 6.0 - 3.0];
        for _ in 0..3 {
            verts.push([c[0] + rnd() * 0.1, c[1] + rnd() * 0.1, c[2] + rnd() * 0.1]);
        }
        faces.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    (verts, faces)
}

/// The six walls of the 8 x 3 x 6 m room centred on the camera, each a grid of square cells
/// of one size (two triangles per cell, shared vertices), about `tris` triangles in all.
fn room_mesh(tris: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let (hx, hy, hz) = (4.0f64, 1.5f64, 3.0f64);
    let area = 8.0 * (hx * hy + hy * hz + hx * hz);
    let cell = (2.0 * area / tris.max(1) as f64).sqrt();
    let (mut verts, mut faces) = (Vec::new(), Vec::new());
    // Each wall: an origin corner and two edge vectors.
    let walls: [([f64; 3], [f64; 3], [f64; 3]); 6] = [
        ([-hx, -hy, hz], [2.0 * hx, 0.0, 0.0], [0.0, 2.0 * hy, 0.0]),
        ([-hx, -hy, -hz], [2.0 * hx, 0.0, 0.0], [0.0, 2.0 * hy, 0.0]),
        ([-hx, -hy, -hz], [0.0, 0.0, 2.0 * hz], [0.0, 2.0 * hy, 0.0]),
        ([hx, -hy, -hz], [0.0, 0.0, 2.0 * hz], [0.0, 2.0 * hy, 0.0]),
        ([-hx, -hy, -hz], [2.0 * hx, 0.0, 0.0], [0.0, 0.0, 2.0 * hz]),
        ([-hx, hy, -hz], [2.0 * hx, 0.0, 0.0], [0.0, 0.0, 2.0 * hz]),
    ];
    for (o, a, b) in walls {
        let len = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let (na, nb) = ((len(a) / cell).ceil() as u32, (len(b) / cell).ceil() as u32);
        let base = verts.len() as u32;
        for j in 0..=nb {
            for i in 0..=na {
                let (s, t) = (f64::from(i) / f64::from(na), f64::from(j) / f64::from(nb));
                verts.push([0, 1, 2].map(|c| o[c] + s * a[c] + t * b[c]));
            }
        }
        for j in 0..nb {
            for i in 0..na {
                let q = base + j * (na + 1) + i;
                faces.push([q, q + 1, q + na + 2]);
                faces.push([q, q + na + 2, q + na + 1]);
            }
        }
    }
    (verts, faces)
}
