//! Times `geloc_ingest::raster::render_depth` on a ScanNet++-sized problem: a closed room of
//! `--tris` random small triangles plus walls, rendered into a 1752 x 1168 pinhole camera
//! (the DSLR `resized_images` size) from inside the room.
//!
//! `cargo run -p geloc-ingest --example raster_bench [--release] -- [tris] [frames]`

use std::time::Instant;

use geloc_core::{Intrinsics, WorldFromCam};
use geloc_ingest::raster::{render_depth, RasterCamera};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let tris = args.first().copied().unwrap_or(500_000);
    let frames = args.get(1).copied().unwrap_or(3);
    // Deterministic pseudo-random triangles (xorshift) in a 8 x 6 x 3 m room around the camera.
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
    let mut checksum = 0.0f64;
    let t0 = Instant::now();
    for _ in 0..frames {
        match render_depth(&verts, &faces, &cam) {
            Ok(d) => checksum += d.iter().map(|&z| f64::from(z)).sum::<f64>(),
            Err(e) => {
                eprintln!("render failed: {e}");
                return;
            }
        }
    }
    let dt = t0.elapsed().as_secs_f64() / frames as f64;
    println!(
        "render_depth: {tris} triangles, 1752x1168, {} threads: {:.1} ms/frame (checksum {checksum:.3})",
        rayon::current_num_threads(),
        dt * 1e3
    );
}
