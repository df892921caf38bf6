//! Times the bilinear remap of [`geloc_ingest::undistort::UndistortMap`] on one thread: a
//! ScanNet++ DSLR-like fisheye camera (RGB with its anonymisation mask, `remap_rgb_and_mask`)
//! and a Waymo-like radial-tangential one (RGB only, `remap_u8`), on a pseudo-random image;
//! prints the median time per image over `runs` (the remap call alone, its output buffers
//! included) and a digest of the output (so that two builds can be compared for speed and for
//! equal bytes).
//!
//! `cargo run --release -p geloc-ingest --example remap_bench -- [WxH] [runs]`
//! (defaults 640x480, 30). `GELOC_SIMD=off` / `avx2` cap the code path as in ingest.
// (A benchmark of fixed, built-in inputs: a failure there is a bug to stop on.)
#![allow(clippy::expect_used)]

use std::time::Instant;

use geloc_core::Intrinsics;
use geloc_ingest::undistort::{pinhole_for_fisheye, Fisheye, Lens, RadTan, UndistortMap};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (w, h) = args
        .first()
        .and_then(|s| s.split_once('x'))
        .and_then(|(a, b)| Some((a.parse::<usize>().ok()?, b.parse::<usize>().ok()?)))
        .unwrap_or((640, 480));
    let runs = args.get(1).and_then(|s| s.parse::<usize>().ok()).unwrap_or(30).max(1);
    let (wf, hf) = (w as f64, h as f64);
    // A fisheye lens like the ScanNet++ DSLR's (scaled to the image), its pinhole target.
    let fish = Fisheye {
        fx: 0.56 * wf,
        fy: 0.56 * wf,
        cx: wf / 2.0 - 0.3,
        cy: hf / 2.0 + 0.4,
        k: [0.03, -0.012, 0.004, -6e-4],
    };
    let k_fish = pinhole_for_fisheye(&fish, w, h).expect("fisheye pinhole");
    let fish_map = UndistortMap::new(&fish, &k_fish, w, h);
    let radtan = RadTan {
        fx: 1.1 * wf,
        fy: 1.1 * wf,
        cx: wf / 2.0,
        cy: hf / 2.0,
        k: [-0.32, 0.12, 3e-4, -2e-4],
    };
    let k_rt = Lens::RadTan(&radtan).pinhole(w, h).unwrap_or(Intrinsics {
        fx: radtan.fx,
        fy: radtan.fy,
        cx: radtan.cx,
        cy: radtan.cy,
    });
    let rt_map = UndistortMap::new(&radtan, &k_rt, w, h);
    // An image with texture at every scale (xorshift), a mask with a few anonymised boxes.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let rgb: Vec<u8> = (0..3 * w * h)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 56) as u8
        })
        .collect();
    let mask: Vec<u8> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let boxed = (x / 40 + y / 40) % 7 == 0 && y % 40 < 20;
            if boxed {
                0
            } else {
                255
            }
        })
        .collect();
    // Times `f` (the remap only); the digest of the last output is taken after the clock.
    let time = |f: &dyn Fn() -> Vec<Vec<u8>>| {
        let mut ts = Vec::with_capacity(runs);
        let mut last = Vec::new();
        for _ in 0..runs {
            let t = Instant::now();
            last = f();
            ts.push(t.elapsed().as_secs_f64());
        }
        ts.sort_by(f64::total_cmp);
        let digest = last.iter().flatten().fold(0xcbf2_9ce4_8422_2325u64, |h, &x| {
            (h ^ u64::from(x)).wrapping_mul(0x100_0000_01b3)
        });
        (ts[ts.len() / 2], digest)
    };
    let (t_fish, s_fish) = time(&|| {
        let (o, m) = fish_map.remap_rgb_and_mask(&rgb, &mask).expect("remap");
        vec![o, m]
    });
    let (t_rt, s_rt) = time(&|| vec![rt_map.remap_u8(&rgb, 3).expect("remap")]);
    println!(
        "{w}x{h} path={:?} runs={runs} fisheye_rgb_mask_ms={:.3} ({:.2} ns/px, digest {s_fish:016x}) \
         radtan_rgb_ms={:.3} ({:.2} ns/px, digest {s_rt:016x})",
        geloc_core::simd::path(),
        t_fish * 1e3,
        t_fish * 1e9 / (w * h) as f64,
        t_rt * 1e3,
        t_rt * 1e9 / (w * h) as f64,
    );
}
