//! Reader benchmark (run by scripts/bench_reader.sh): builds training shards from synthetic
//! scenes (canonical images 512x384), exports the same views in a DUSt3R-style layout (JPEG
//! with the shards' JPEG settings, 16-bit depth PNG in millimetres, cameras JSON turned into
//! npz by the Python helper), then measures, on one thread, pairs per second of
//! 1. the batch reader (two decoded images, both point grids, poses, correspondences);
//! 2. the JPEG-decode-only bound: decoding the same two JPEG byte strings per pair with the
//!    reader's decoder into a preallocated buffer;
//! 3. diagnostic: the same decode through the `image` crate's wrapper (the reader's decoder
//!    before this benchmark's work);
//!
//! and the batch reader on all threads. Every phase runs `rounds` times; each round's rate is
//! measured in wall time and in process CPU time (user + system of all threads, from
//! /proc/self/task/*/schedstat), and the medians are reported: on a loaded machine the CPU
//! rate is the per-core rate. Batches hold no view twice (as an epoch plan over a large
//! dataset), so reader and bound decode the same two JPEGs per pair; the chain-order run
//! (consecutive pairs share views, decoded once per batch) is reported separately.
//! Prints one JSON object.
//!
//! Usage: bench_reader OUT_DIR [scenes] [frames] [batch] [rounds] [src_width] [src_height]
//!        [jpeg_quality] [jpeg_subsampling 4:2:0|4:4:4]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::io::Cursor;
use std::path::Path;
use std::time::Instant;

use geloc_corr3d2d::DepthTestConfig;
use geloc_synth::{Rig, Scene, SceneSpec};
use geloc_train::synthetic::{SynthScene, SynthSource};
use geloc_train::{build, BuildOptions, JpegSettings, PairBatch, TrainSet};
use image::ImageDecoder;

/// CPU time (user + system) of every live thread of this process, in seconds.
fn process_cpu_s() -> f64 {
    let mut ns = 0u64;
    for t in std::fs::read_dir("/proc/self/task").unwrap() {
        let p = t.unwrap().path().join("schedstat");
        // A thread may exit between the listing and the read.
        if let Ok(s) = std::fs::read_to_string(p) {
            ns += s.split_whitespace().next().unwrap().parse::<u64>().unwrap();
        }
    }
    ns as f64 * 1e-9
}

/// Load averages (1, 5, 15 min).
fn loadavg() -> String {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap();
    s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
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

/// Median (wall, CPU) rates of `rounds` runs of `f`, which returns how many pairs it did.
fn rates(rounds: usize, mut f: impl FnMut() -> usize) -> (f64, f64) {
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let (t, c) = (Instant::now(), process_cpu_s());
        let n = f() as f64;
        wall.push(n / t.elapsed().as_secs_f64());
        cpu.push(n / (process_cpu_s() - c).max(1e-9));
    }
    (median(wall), median(cpu))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = Path::new(args.get(1).expect(
        "usage: bench_reader OUT_DIR [scenes] [frames] [batch] [rounds] [src_w] [src_h] [q] [sub]",
    ));
    let num = |i: usize, d: usize| args.get(i).map_or(d, |s| s.parse().unwrap());
    let (scenes, frames, batch, rounds) = (num(2, 4), num(3, 16), num(4, 32), num(5, 3).max(1));
    // Source (raw) image size; the shards always store the 512x384 canonical image.
    let (src_w, src_h) = (num(6, 512), num(7, 384));
    let mut opts = BuildOptions::default();
    opts.set.fsync = false;
    opts.jpeg_quality = num(8, usize::from(opts.jpeg_quality)) as u8;
    if let Some(s) = args.get(9) {
        opts.jpeg_subsampling = s.parse().unwrap();
    }
    let jpeg = opts.jpeg();
    let load_start = loadavg();
    let rigs = [Rig::Orbit, Rig::Indoor, Rig::Scattered, Rig::Drive];
    let source = SynthSource {
        scenes: (0..scenes)
            .map(|i| SynthScene {
                dataset: "synth".into(),
                scene: format!("scene{i:03}"),
                data: Scene::generate(&SceneSpec::new(
                    rigs[i % rigs.len()],
                    frames,
                    src_w,
                    src_h,
                    100 + i as u64,
                ))
                .unwrap(),
                has_depth: true,
                metric: true,
            })
            .collect(),
    };
    let mut pairs = source.chain_pairs(1, &[384]);
    pairs.0.extend(source.chain_pairs(2, &[384]).0);
    let shards = out.join("shards");
    // BENCH_REUSE=1: measure the shards and files a previous run with the same arguments
    // wrote (the script's later rounds), without building again.
    let reuse = std::env::var("BENCH_REUSE").is_ok_and(|v| v == "1")
        && shards.join("manifest.json").exists()
        && out.join("dust3r").join("pairs.json").exists();
    let (mut build_s, mut build_cpu_s) = (f64::NAN, f64::NAN);
    if !reuse {
        let _ = std::fs::remove_dir_all(&shards);
        let (t, c) = (Instant::now(), process_cpu_s());
        build(&source, &pairs, &shards, &opts).unwrap();
        (build_s, build_cpu_s) = (t.elapsed().as_secs_f64(), process_cpu_s() - c);
        export_dust3r_layout(&source, &pairs.0, &out.join("dust3r"), &jpeg);
    }

    let set = TrainSet::open(shards.join("manifest.json")).unwrap();
    let ids: Vec<(u64, u64)> =
        pairs.0.iter().map(|p| (set.id_of(&p.a).unwrap(), set.id_of(&p.b).unwrap())).collect();
    // Batches as an epoch plan over a large dataset delivers them: shuffled (seeded), no view
    // twice in one batch (greedy packing), so the reader decodes two JPEGs per pair, as the
    // bound and the Python loader do. `chain` keeps the chain order, where consecutive pairs
    // share views (the reader decodes a shared view once per batch).
    let packed = pack_distinct(&shuffled(&ids, 7), batch);
    let chain: Vec<Vec<(u64, u64)>> = ids.chunks(batch).map(<[_]>::to_vec).collect();
    let cfg = DepthTestConfig::default();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let all = rayon::ThreadPoolBuilder::new().build().unwrap();
    let mut buf = PairBatch::new(384, batch).unwrap();
    let checksum = std::cell::Cell::new(0u64);
    let mut run_reader = |pool: &rayon::ThreadPool, batches: &[Vec<(u64, u64)>]| {
        let mut n = 0usize;
        for chunk in batches {
            pool.install(|| set.read_pairs(chunk, &cfg, &mut buf)).unwrap();
            let ok: u64 = buf.corr_depth_ok.iter().map(|&x| u64::from(x)).sum();
            checksum.set(checksum.get().wrapping_add(ok));
            n += chunk.len();
        }
        n
    };
    run_reader(&one, &packed); // warm-up (page cache, allocations)
    let reader_1 = rates(rounds, || run_reader(&one, &packed));
    let reader_chain_1 = rates(rounds, || run_reader(&one, &chain));
    let distinct = |bs: &[Vec<(u64, u64)>]| {
        let views: usize = bs
            .iter()
            .map(|b| b.iter().flat_map(|&(a, c)| [a, c]).collect::<BTreeSet<_>>().len())
            .sum();
        views as f64 / bs.iter().map(Vec::len).sum::<usize>().max(1) as f64
    };
    // JPEG-decode-only bound on the same bytes, one thread, preallocated output.
    let jpegs: Vec<Vec<u8>> = (0..set.len())
        .map(|id| set.shard_set().get(id).unwrap().field("jpeg").unwrap().stored().to_vec())
        .collect();
    let sizes: Vec<(usize, usize)> =
        jpegs.iter().map(|j| geloc_train::jpeg::dimensions(j).unwrap()).collect();
    let mut img = vec![0u8; 512 * 512 * 3];
    let mut decode_pairs = |image_crate: bool| {
        for &(a, b) in &ids {
            for id in [a as usize, b as usize] {
                let (w, h) = sizes[id];
                let px = &mut img[..w * h * 3];
                if image_crate {
                    let dec =
                        image::codecs::jpeg::JpegDecoder::new(Cursor::new(&jpegs[id][..])).unwrap();
                    dec.read_image(px).unwrap();
                } else {
                    geloc_train::jpeg::decode_rgb_into(&jpegs[id], w, h, px).unwrap();
                }
                checksum.set(checksum.get().wrapping_add(u64::from(px[px.len() / 2])));
            }
        }
        ids.len()
    };
    let decode_1 = rates(rounds, || decode_pairs(false));
    let decode_image_crate_1 = rates(rounds, || decode_pairs(true));
    // All threads last: its idle workers spin for a moment after each batch.
    let reader_all = rates(rounds, || run_reader(&all, &packed));
    let jpeg_bytes: usize = jpegs.iter().map(Vec::len).sum();
    println!(
        "{{\"source_size\": [{src_w}, {src_h}], \"jpeg_quality\": {}, \"jpeg_subsampling\": \"{}\", \
         \"views\": {}, \"pairs\": {}, \"batch\": {batch}, \"rounds\": {rounds}, \
         \"threads_all\": {}, \"loadavg_start\": \"{load_start}\", \"loadavg_end\": \"{}\", \
         \"build_seconds\": {}, \"build_cpu_seconds\": {}, \
         \"mean_jpeg_bytes\": {}, \
         \"reader_pairs_per_s_1thread\": {:.1}, \"reader_pairs_per_cpu_s_1thread\": {:.1}, \
         \"jpeg_decode_only_pairs_per_s_1thread\": {:.1}, \"jpeg_decode_only_pairs_per_cpu_s_1thread\": {:.1}, \
         \"reader_over_decode_bound\": {:.3}, \"reader_over_decode_bound_cpu\": {:.3}, \
         \"image_crate_decode_pairs_per_cpu_s_1thread\": {:.1}, \
         \"reader_pairs_per_s_all_threads\": {:.1}, \"reader_pairs_per_cpu_s_all_threads\": {:.1}, \
         \"decoded_views_per_pair\": {:.3}, \"reader_pairs_per_cpu_s_1thread_chain_order\": {:.1}, \
         \"chain_order_decoded_views_per_pair\": {:.3}, \"checksum\": {}}}",
        jpeg.quality,
        jpeg.subsampling,
        set.len(),
        ids.len(),
        all.current_num_threads(),
        loadavg(),
        json_num(build_s),
        json_num(build_cpu_s),
        jpeg_bytes / jpegs.len().max(1),
        reader_1.0,
        reader_1.1,
        decode_1.0,
        decode_1.1,
        reader_1.0 / decode_1.0,
        reader_1.1 / decode_1.1,
        decode_image_crate_1.1,
        reader_all.0,
        reader_all.1,
        distinct(&packed),
        reader_chain_1.1,
        distinct(&chain),
        checksum.get()
    );
}

/// A JSON number with 3 decimals, or `null` for NaN.
fn json_num(x: f64) -> String {
    if x.is_nan() {
        "null".into()
    } else {
        format!("{x:.3}")
    }
}

/// `v` in a seeded pseudo-random order (xorshift Fisher-Yates).
fn shuffled(v: &[(u64, u64)], seed: u64) -> Vec<(u64, u64)> {
    let mut out = v.to_vec();
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for i in (1..out.len()).rev() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        out.swap(i, (x % (i as u64 + 1)) as usize);
    }
    out
}

/// Greedy batches of at most `batch` pairs in which no view appears twice.
fn pack_distinct(pairs: &[(u64, u64)], batch: usize) -> Vec<Vec<(u64, u64)>> {
    let mut out = Vec::new();
    let mut pending = pairs.to_vec();
    while !pending.is_empty() {
        let (mut used, mut b, mut rest) = (BTreeSet::new(), Vec::new(), Vec::new());
        for p in pending {
            if b.len() < batch && !used.contains(&p.0) && !used.contains(&p.1) {
                used.insert(p.0);
                used.insert(p.1);
                b.push(p);
            } else {
                rest.push(p);
            }
        }
        out.push(b);
        pending = rest;
    }
    out
}

/// DUSt3R-style files of the same views: `<key>.jpg` (encoded with the shards' settings
/// `jpeg`), `<key>.depth.png` (u16 millimetres, 0 invalid), `cameras.json` (K,
/// world_from_cam per key) and `pairs.json`.
fn export_dust3r_layout(
    source: &SynthSource,
    pairs: &[geloc_train::PairEntry],
    dir: &Path,
    jpeg: &JpegSettings,
) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    let mut cams = serde_json::Map::new();
    for sc in &source.scenes {
        for i in 0..sc.data.len() {
            let f = sc.data.render_frame(i).unwrap();
            let key = geloc_train::synthetic::synth_key(&sc.dataset, &sc.scene, i);
            let stem = key.replace('/', "__");
            let jpg = geloc_train::jpeg::encode_rgb(&f.rgb, f.width, f.height, jpeg).unwrap();
            std::fs::write(dir.join(format!("{stem}.jpg")), jpg).unwrap();
            let mm: Vec<u16> = f
                .depth
                .data()
                .iter()
                .map(|&z| (f64::from(z) * 1000.0).round().clamp(0.0, 65535.0) as u16)
                .collect();
            let file = std::fs::File::create(dir.join(format!("{stem}.depth.png"))).unwrap();
            let mut enc =
                png::Encoder::new(std::io::BufWriter::new(file), f.width as u32, f.height as u32);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Sixteen);
            let bytes: Vec<u8> = mm.iter().flat_map(|v| v.to_be_bytes()).collect();
            enc.write_header().unwrap().write_image_data(&bytes).unwrap();
            let m = f.world_from_cam.matrix4();
            let rows: Vec<f64> = (0..16).map(|j| m[(j / 4, j % 4)]).collect();
            let k = f.intrinsics;
            cams.insert(
                stem,
                serde_json::json!({"K": [k.fx, k.fy, k.cx, k.cy], "world_from_cam": rows}),
            );
        }
    }
    std::fs::write(dir.join("cameras.json"), serde_json::to_vec(&cams).unwrap()).unwrap();
    let list: Vec<[String; 2]> =
        pairs.iter().map(|p| [p.a.replace('/', "__"), p.b.replace('/', "__")]).collect();
    std::fs::write(dir.join("pairs.json"), serde_json::to_vec(&list).unwrap()).unwrap();
}
