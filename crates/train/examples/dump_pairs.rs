//! Dump what the Rust reader delivers for some pairs, as `.npy` files, so that another
//! implementation (the Python package's tests, tests/python/test_py_cli_shards.py) can compare
//! its output with the Rust reader's, value for value.
//!
//! Usage: dump_pairs MANIFEST OUT_DIR SHORT KEY_A,KEY_B [KEY_A,KEY_B ...]
//!
//! For pair i (view keys `dataset/scene/frame`, read with `TrainSet::pair` at bucket short
//! side SHORT, default depth test) it writes `OUT_DIR/pair{i}_{name}.npy` for `rgb1`, `rgb2`
//! (u8 `[H, W, 3]`), `points1`, `points2` (f32 `[rows, cols, 3]`), `valid1`, `valid2` (u8
//! `[rows, cols]`), `k1`, `k2` (f64 `[4]`, delivered fx, fy, cx, cy), `world_from_cam1`,
//! `world_from_cam2`, `cam2_from_cam1`, `cam1_from_cam2` (f64 `[4, 4]`, row-major), and when
//! both views have depth `corr_pixels` (f32 `[n, 2]`), `corr_in_image`, `corr_depth_ok` (u8
//! `[n]`); then the batch reader's output for all pairs (`TrainSet::read_pairs`) as
//! `batch_{field}.npy` with the layouts of `PairBatch`; and `OUT_DIR/pairs.json` with ids,
//! keys, flags and crops.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use geloc_corr3d2d::DepthTestConfig;
use geloc_train::{PairBatch, TrainSet};
use serde_json::json;

/// One `.npy` (format version 1.0) of little-endian `data` with dtype `descr`.
fn write_npy(path: &Path, descr: &str, shape: &[usize], data: &[u8]) {
    let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
    let shape_txt = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_txt}, }}");
    // Magic (6) + version (2) + header length (2) + header + '\n', a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&u16::try_from(header.len()).unwrap().to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    std::fs::write(path, out).unwrap();
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn u32s(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn u64s(v: &[u64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn rows16<A, B>(t: &geloc_core::Transform<A, B>) -> Vec<f64> {
    let m = t.matrix4();
    (0..16).map(|i| m[(i / 4, i % 4)]).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    assert!(args.len() >= 5, "usage: dump_pairs MANIFEST OUT_DIR SHORT KEY_A,KEY_B [...]");
    let set = TrainSet::open(&args[1]).unwrap();
    let out = Path::new(&args[2]);
    std::fs::create_dir_all(out).unwrap();
    let short: usize = args[3].parse().unwrap();
    let cfg = DepthTestConfig::default();
    let mut ids = Vec::new();
    let mut listing = Vec::new();
    for (i, spec) in args[4..].iter().enumerate() {
        let (a, b) = spec.split_once(',').expect("pair as KEY_A,KEY_B");
        let (ia, ib) = (set.id_of(a).unwrap(), set.id_of(b).unwrap());
        ids.push((ia, ib));
        let p = set.pair(ia, ib, short, &cfg).unwrap();
        let file = |name: &str| out.join(format!("pair{i}_{name}.npy"));
        let mut views = Vec::new();
        for (j, v) in [(1, &p.view1), (2, &p.view2)] {
            let (w, h) = (v.crop.width, v.crop.height);
            write_npy(&file(&format!("rgb{j}")), "|u1", &[h, w, 3], &v.rgb);
            let flat: Vec<f32> = v.points.iter().flatten().copied().collect();
            write_npy(&file(&format!("points{j}")), "<f4", &[v.rows, v.cols, 3], &f32s(&flat));
            write_npy(&file(&format!("valid{j}")), "|u1", &[v.rows, v.cols], &v.valid);
            let k = [v.k.fx, v.k.fy, v.k.cx, v.k.cy];
            write_npy(&file(&format!("k{j}")), "<f8", &[4], &f64s(&k));
            let pose = f64s(&v.info.world_from_cam_rows);
            write_npy(&file(&format!("world_from_cam{j}")), "<f8", &[4, 4], &pose);
            views.push(json!({
                "key": v.info.key, "id": v.info.id, "metric": v.info.metric,
                "has_depth": v.info.has_depth, "portrait": v.info.portrait,
                "canonical_size": [v.info.width, v.info.height], "served": v.info.served,
                "crop": [v.crop.left, v.crop.top, v.crop.width, v.crop.height],
                "dataset": v.info.meta.dataset, "scene": v.info.meta.scene,
                "frame": v.info.meta.frame,
            }));
        }
        write_npy(&file("cam2_from_cam1"), "<f8", &[4, 4], &f64s(&rows16(&p.cam2_from_cam1)));
        write_npy(&file("cam1_from_cam2"), "<f8", &[4, 4], &f64s(&rows16(&p.cam1_from_cam2)));
        if let Some(c) = &p.corr {
            let n = c.in_image.len();
            let px: Vec<f32> = c.pixels.iter().flatten().copied().collect();
            write_npy(&file("corr_pixels"), "<f4", &[n, 2], &f32s(&px));
            write_npy(&file("corr_in_image"), "|u1", &[n], &c.in_image);
            write_npy(&file("corr_depth_ok"), "|u1", &[n], &c.depth_ok);
        }
        listing.push(json!({"view1": views[0], "view2": views[1], "corr": p.corr.is_some()}));
    }
    let mut b = PairBatch::new(short, ids.len()).unwrap();
    set.read_pairs(&ids, &cfg, &mut b).unwrap();
    let n = ids.len();
    let (px, g) = (512 * short, 64 * (short / 8));
    let bf = |name: &str| out.join(format!("batch_{name}.npy"));
    write_npy(&bf("rgb1"), "|u1", &[n, px * 3], &b.rgb1);
    write_npy(&bf("rgb2"), "|u1", &[n, px * 3], &b.rgb2);
    write_npy(&bf("size1"), "<u4", &[n, 2], &u32s(&b.size1));
    write_npy(&bf("size2"), "<u4", &[n, 2], &u32s(&b.size2));
    write_npy(&bf("points1"), "<f4", &[n, g, 3], &f32s(&b.points1));
    write_npy(&bf("points2"), "<f4", &[n, g, 3], &f32s(&b.points2));
    write_npy(&bf("valid1"), "|u1", &[n, g], &b.valid1);
    write_npy(&bf("valid2"), "|u1", &[n, g], &b.valid2);
    write_npy(&bf("k1"), "<f8", &[n, 4], &f64s(&b.k1));
    write_npy(&bf("k2"), "<f8", &[n, 4], &f64s(&b.k2));
    write_npy(&bf("cam2_from_cam1"), "<f8", &[n, 4, 4], &f64s(&b.cam2_from_cam1));
    write_npy(&bf("corr_pixels"), "<f4", &[n, g, 2], &f32s(&b.corr_pixels));
    write_npy(&bf("corr_depth_ok"), "|u1", &[n, g], &b.corr_depth_ok);
    write_npy(&bf("ids"), "<u8", &[n, 2], &u64s(&b.ids));
    let doc = json!({"manifest": args[1], "short": short, "pairs": listing});
    std::fs::write(out.join("pairs.json"), serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
}
