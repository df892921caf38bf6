//! Reader benchmark (run by scripts/bench_reader.sh): builds training shards from synthetic
//! 512x384 scenes, exports the same views in a DUSt3R-style layout (JPEG, 16-bit depth PNG in
//! millimetres, cameras JSON turned into npz by the Python helper), then measures, on one
//! thread, pairs per second of
//! 1. the batch reader (two decoded images, both point grids, poses, correspondences);
//! 2. the JPEG-decode-only bound: decoding the same two JPEG byte strings per pair;
//!
//! and the batch reader on all threads. Batches hold no view twice (as an epoch plan over a
//! large dataset), so reader and bound decode the same two JPEGs per pair; the chain-order
//! run (consecutive pairs share views, decoded once per batch) is reported separately.
//! Prints one JSON object.
//!
//! Usage: bench_reader OUT_DIR [scenes] [frames] [batch] [rounds] [src_width] [src_height]

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::io::Cursor;
use std::path::Path;
use std::time::Instant;

use geloc_corr3d2d::DepthTestConfig;
use geloc_synth::{Rig, Scene, SceneSpec};
use geloc_train::synthetic::{SynthScene, SynthSource};
use geloc_train::{build, BuildOptions, PairBatch, TrainSet};
use image::ImageDecoder;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out =
        Path::new(args.get(1).expect(
            "usage: bench_reader OUT_DIR [scenes] [frames] [batch] [rounds] [src_w] [src_h]",
        ));
    let num = |i: usize, d: usize| args.get(i).map_or(d, |s| s.parse().unwrap());
    let (scenes, frames, batch, rounds) = (num(2, 4), num(3, 16), num(4, 32), num(5, 3));
    // Source (raw) image size; the shards always store the 512x384 canonical image.
    let (src_w, src_h) = (num(6, 512), num(7, 384));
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
    let t = Instant::now();
    let mut opts = BuildOptions::default();
    opts.set.fsync = false;
    let summary = build(&source, &pairs, &shards, &opts).unwrap();
    let build_s = t.elapsed().as_secs_f64();
    export_dust3r_layout(&source, &pairs.0, &out.join("dust3r"));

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
    let mut checksum = 0u64;
    let mut run_reader = |pool: &rayon::ThreadPool, batches: &[Vec<(u64, u64)>]| {
        let t = Instant::now();
        let mut n = 0usize;
        for _ in 0..rounds {
            for chunk in batches {
                pool.install(|| set.read_pairs(chunk, &cfg, &mut buf)).unwrap();
                checksum = checksum
                    .wrapping_add(buf.corr_depth_ok.iter().map(|&x| u64::from(x)).sum::<u64>());
                n += chunk.len();
            }
        }
        n as f64 / t.elapsed().as_secs_f64()
    };
    run_reader(&one, &packed); // warm-up (page cache, allocations)
    let reader_1 = run_reader(&one, &packed);
    let reader_chain_1 = run_reader(&one, &chain);
    let reader_all = run_reader(&all, &packed);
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
    let mut img = vec![0u8; 512 * 384 * 3];
    let t = Instant::now();
    let mut n = 0usize;
    for _ in 0..rounds {
        for &(a, b) in &ids {
            for id in [a, b] {
                let dec =
                    image::codecs::jpeg::JpegDecoder::new(Cursor::new(&jpegs[id as usize][..]))
                        .unwrap();
                dec.read_image(&mut img).unwrap();
                checksum = checksum.wrapping_add(u64::from(img[img.len() / 2]));
            }
            n += 1;
        }
    }
    let decode_1 = n as f64 / t.elapsed().as_secs_f64();
    let jpeg_bytes: usize = jpegs.iter().map(Vec::len).sum();
    println!(
        "{{\"source_size\": [{src_w}, {src_h}], \"views\": {}, \"pairs\": {}, \"batch\": {batch}, \"rounds\": {rounds}, \
         \"threads_all\": {}, \"build_seconds\": {build_s:.3}, \"mean_jpeg_bytes\": {}, \
         \"reader_pairs_per_s_1thread\": {reader_1:.1}, \"jpeg_decode_only_pairs_per_s_1thread\": {decode_1:.1}, \
         \"reader_over_decode_bound\": {:.3}, \"reader_pairs_per_s_all_threads\": {reader_all:.1}, \
         \"decoded_views_per_pair\": {:.3}, \"reader_pairs_per_s_1thread_chain_order\": {reader_chain_1:.1}, \
         \"chain_order_decoded_views_per_pair\": {:.3}, \"checksum\": {checksum}}}",
        summary.views_written,
        ids.len(),
        all.current_num_threads(),
        jpeg_bytes / jpegs.len().max(1),
        reader_1 / decode_1,
        distinct(&packed),
        distinct(&chain)
    );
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

/// DUSt3R-style files of the same views: `<key>.jpg` (quality 95), `<key>.depth.png` (u16
/// millimetres, 0 invalid), `cameras.json` (K, world_from_cam per key) and `pairs.json`.
fn export_dust3r_layout(source: &SynthSource, pairs: &[geloc_train::PairEntry], dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let mut cams = serde_json::Map::new();
    for sc in &source.scenes {
        for i in 0..sc.data.len() {
            let f = sc.data.render_frame(i).unwrap();
            let key = geloc_train::synthetic::synth_key(&sc.dataset, &sc.scene, i);
            let stem = key.replace('/', "__");
            let mut jpg = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 95)
                .encode(&f.rgb, f.width as u32, f.height as u32, image::ExtendedColorType::Rgb8)
                .unwrap();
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
