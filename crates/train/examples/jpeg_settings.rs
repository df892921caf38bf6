//! JPEG settings of the canonical images, measured (docs/TRAINING_SHARDS.md, section 7):
//! for each quality x chroma subsampling, the PSNR of the decoded canonical image against the
//! canonical image before encoding (the store's image after the DUSt3R crop/resize), the
//! bytes, and encode / decode CPU time per image (the decoder is the reader's). Images: real
//! photos (JPEG or PNG paths given on the command line, principal point at the centre) and
//! synthetic frames (`geloc-synth`, 512x384 and 1024x768 sources), all made canonical at
//! 512x384. Rounds interleave the settings, so load drift hits them alike; times are
//! medians over rounds of per-image process CPU time (/proc/self/task/*/schedstat).
//! Prints one JSON line per setting.
//!
//! Usage: jpeg_settings ROUNDS [IMAGE...]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use geloc_core::resolution::apply::apply_plan_rgb;
use geloc_core::resolution::{plan_crop_resize, Filter};
use geloc_core::Intrinsics;
use geloc_synth::{Rig, Scene, SceneSpec};
use geloc_train::jpeg::{decode_rgb_into, encode_rgb};
use geloc_train::{JpegSettings, Subsampling};

fn cpu_s() -> f64 {
    let mut ns = 0u64;
    for t in std::fs::read_dir("/proc/self/task").unwrap() {
        if let Ok(s) = std::fs::read_to_string(t.unwrap().path().join("schedstat")) {
            ns += s.split_whitespace().next().unwrap().parse::<u64>().unwrap();
        }
    }
    ns as f64 * 1e-9
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let se: f64 = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
    10.0 * (255.0f64.powi(2) * a.len() as f64 / se.max(1e-12)).log10()
}

/// The canonical 512x384 image of an RGB source with K `k`.
fn canonical(rgb: &[u8], w: usize, h: usize, k: &Intrinsics) -> Vec<u8> {
    let plan = plan_crop_resize(w, h, k, (512, 384), false, 0).unwrap();
    assert_eq!(plan.output_size(), (512, 384));
    apply_plan_rgb(rgb, w, h, &plan, Filter::dust3r(plan.rescale.scale)).unwrap()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds: usize = args.get(1).map_or(5, |s| s.parse().unwrap());
    // (group, canonical image)
    let mut images: Vec<(&str, Vec<u8>)> = Vec::new();
    for path in &args[2.min(args.len())..] {
        let img = image::open(path).unwrap().to_rgb8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        let f = w.max(h) as f64;
        let k = Intrinsics::new(f, f, w as f64 / 2.0 - 0.5, h as f64 / 2.0 - 0.5).unwrap();
        images.push(("real", canonical(img.as_raw(), w, h, &k)));
    }
    for (i, rig) in [Rig::Orbit, Rig::Indoor, Rig::Scattered, Rig::Drive].into_iter().enumerate() {
        for (w, h) in [(512, 384), (1024, 768)] {
            let scene = Scene::generate(&SceneSpec::new(rig, 2, w, h, 100 + i as u64)).unwrap();
            for j in 0..scene.len() {
                let fr = scene.render_frame(j).unwrap();
                images.push(("synthetic", canonical(&fr.rgb, w, h, &fr.intrinsics)));
            }
        }
    }
    let mut settings = Vec::new();
    for q in [85u8, 90, 95] {
        for s in [Subsampling::S444, Subsampling::S420] {
            settings.push(JpegSettings { quality: q, subsampling: s });
        }
    }
    let mut enc_t = vec![Vec::new(); settings.len()];
    let mut dec_t = vec![Vec::new(); settings.len()];
    let mut encoded: Vec<Vec<Vec<u8>>> = vec![Vec::new(); settings.len()];
    let mut out = vec![0u8; 512 * 384 * 3];
    for round in 0..rounds {
        for (si, s) in settings.iter().enumerate() {
            let c = cpu_s();
            let bytes: Vec<Vec<u8>> =
                images.iter().map(|(_, im)| encode_rgb(im, 512, 384, s).unwrap()).collect();
            enc_t[si].push((cpu_s() - c) / images.len() as f64);
            let c = cpu_s();
            for b in &bytes {
                decode_rgb_into(b, 512, 384, &mut out).unwrap();
            }
            dec_t[si].push((cpu_s() - c) / images.len() as f64);
            if round == 0 {
                encoded[si] = bytes;
            }
        }
    }
    for (si, s) in settings.iter().enumerate() {
        let mut line = format!(
            "{{\"quality\": {}, \"subsampling\": \"{}\", \"images\": {}, \"rounds\": {rounds}, \
             \"encode_ms\": {:.3}, \"decode_ms\": {:.3}",
            s.quality,
            s.subsampling,
            images.len(),
            median(enc_t[si].clone()) * 1e3,
            median(dec_t[si].clone()) * 1e3
        );
        for group in ["real", "synthetic"] {
            let (mut ps, mut bytes) = (Vec::new(), 0usize);
            for ((g, im), b) in images.iter().zip(&encoded[si]) {
                if *g == group {
                    decode_rgb_into(b, 512, 384, &mut out).unwrap();
                    ps.push(psnr(im, &out));
                    bytes += b.len();
                }
            }
            if ps.is_empty() {
                continue;
            }
            let n = ps.len();
            let min = ps.iter().copied().fold(f64::INFINITY, f64::min);
            line += &format!(
                ", \"{group}\": {{\"n\": {n}, \"psnr_mean_db\": {:.2}, \"psnr_min_db\": {min:.2}, \
                 \"mean_bytes\": {}}}",
                ps.iter().sum::<f64>() / n as f64,
                bytes / n
            );
        }
        println!("{line}}}");
    }
}
