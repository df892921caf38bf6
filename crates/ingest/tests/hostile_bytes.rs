#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Every parser on deterministically mutated copies of valid inputs (byte flips, overwrites
//! with extreme values, truncations, duplicated spans): each must return `Ok` or `Err`, never
//! panic, and stay within small allocation limits. A panic fails the test.

use std::path::{Path, PathBuf};

use geloc_ingest::formats::{
    cam_txt, colmap, exr, float3, hdf5, image_size, jgz, npy, pfm, pincam, png16, re10k, tfrecord,
    traj, waymo_proto,
};
use geloc_ingest::Limits;

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fx(name: &str) -> Vec<u8> {
    std::fs::read(manifest().join("tests/fixtures").join(name)).unwrap()
}

fn real(rel: &str) -> Vec<u8> {
    std::fs::read(manifest().join("../../../shared/data/real").join(rel)).unwrap()
}

/// xorshift64*: deterministic, seed per input.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(src: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = src.to_vec();
    // Bias towards the header: most of the interesting lengths live in the first bytes.
    let pos = |rng: &mut Rng, len: usize| {
        if rng.below(2) == 0 {
            rng.below(len.min(256))
        } else {
            rng.below(len)
        }
    };
    for _ in 0..1 + rng.below(4) {
        if b.is_empty() {
            break;
        }
        let p = pos(rng, b.len());
        match rng.below(5) {
            0 => b[p] ^= 1 << rng.below(8),
            1 => {
                let v: [u8; 8] = if rng.below(2) == 0 {
                    [0xff; 8]
                } else {
                    (1u64 << (20 + rng.below(40))).to_le_bytes()
                };
                for (i, x) in v.iter().enumerate().take(b.len() - p) {
                    b[p + i] = *x;
                }
            }
            2 => b.truncate(p),
            3 => {
                let q = (p + rng.below(64)).min(b.len());
                let span = b[p..q].to_vec();
                b.splice(p..p, span);
            }
            _ => b[p] = b"0123456789-. \n"[rng.below(14)],
        }
    }
    b
}

fn limits() -> Limits {
    Limits {
        max_file_bytes: 16 << 20,
        max_array_bytes: 16 << 20,
        max_dim: 1 << 16,
        max_items: 1 << 20,
        max_record_bytes: 8 << 20,
    }
}

/// `GELOC_FUZZ_SCALE=N` multiplies the rounds for a deeper local run (default 1).
fn fuzz(name: &str, src: &[u8], rounds: usize, parse: impl Fn(&[u8])) {
    let scale: usize =
        std::env::var("GELOC_FUZZ_SCALE").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let rounds = rounds * scale.max(1);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15
        ^ name.bytes().fold(0u64, |h, c| h.wrapping_mul(31).wrapping_add(u64::from(c))));
    parse(src);
    for _ in 0..rounds {
        parse(&mutate(src, &mut rng));
    }
}

fn with_file(dir: &Path, name: &str, bytes: &[u8], f: impl FnOnce(&Path)) {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    f(&p);
}

#[test]
fn binary_parsers_survive_mutations() {
    let l = limits();
    let c = "colmap/test_colmap_bin/dense/0/sparse";
    fuzz("cameras.bin", &real(&format!("{c}/cameras.bin")), 400, |b| {
        drop(colmap::parse_cameras_bin(b, &l))
    });
    let images = real(&format!("{c}/images.bin"));
    fuzz("images.bin", &images[..images.len().min(20_000)], 300, |b| {
        drop(colmap::parse_images_bin(b, &l))
    });
    let points = real(&format!("{c}/points3D.bin"));
    fuzz("points3D.bin", &points[..points.len().min(20_000)], 300, |b| {
        drop(colmap::parse_points3d_bin(b, &l))
    });
    for f in
        ["f4.npy", "f8_fortran.npy", "structured_v3.npy", "staticthings_pairs_like.npy", "u2.npy"]
    {
        fuzz(f, &fx(f), 400, |b| {
            if let Ok(a) = npy::parse_npy(b, &l) {
                let _ = (
                    a.to_f64(),
                    a.to_i64(),
                    a.to_strings(),
                    a.field_i64("seq"),
                    a.field_strings("scene"),
                );
            }
        });
    }
    fuzz("grey_le.pfm", &fx("grey_le.pfm"), 400, |b| drop(pfm::parse_pfm(b, &l)));
    fuzz("colour_be.pfm", &fx("colour_be.pfm"), 400, |b| drop(pfm::parse_pfm(b, &l)));
    fuzz("flow_3d.float3", &fx("flow_3d.float3"), 400, |b| drop(float3::parse_float3(b, &l)));
    fuzz("frame_annotations.jgz", &fx("frame_annotations.jgz"), 300, |b| {
        drop(jgz::parse_jgz::<Vec<jgz::FrameAnnotation>>(b, &l))
    });
    let mut png_bytes = Vec::new();
    png16::encode_png16(
        &mut png_bytes,
        &png16::Gray16 { width: 40, height: 30, data: (0..1200).map(|v| v * 50).collect() },
    )
    .unwrap();
    fuzz("depth.png", &png_bytes, 300, |b| {
        drop(png16::decode_png16(b, &l));
        drop(image_size::image_dimensions(b));
    });
    let e = exr::encode_exr_depth(40, 30, &vec![1.5; 1200], true).unwrap();
    fuzz("depth.exr", &e, 300, |b| drop(exr::decode_exr_depth(b, &l)));
    // Waymo: the first 4 KiB of the real frame as a protobuf, and TFRecord framing.
    let tf = real("waymo/pvps_data_one_frame.tfrecord");
    fuzz("frame.pb", &tf[12..4096], 300, |b| drop(waymo_proto::decode_frame(b)));
    fuzz("tfrecord", &tf[..4096], 300, |b| {
        let r = tfrecord::TfRecordReader::new(b, Path::new("m.tfrecord"), &l);
        for rec in r {
            drop(rec);
        }
    });
}

#[test]
fn text_parsers_survive_mutations() {
    let l = limits();
    let t = |rel: &str| String::from_utf8(real(rel)).unwrap();
    let m = "colmap/maupertuis/reconstruction";
    let cams = t(&format!("{m}/cameras.txt"));
    let imgs: String = t(&format!("{m}/images.txt")).chars().take(8000).collect();
    let pts: String = t(&format!("{m}/points3D.txt")).chars().take(8000).collect();
    let re = t("realestate10k/0bf152ef84195293.txt");
    let cam = "extrinsic\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n\nintrinsic\n500 0 320\n0 500 240\n0 0 1\n\n0.5 0.01 192 2.4\n";
    let run = |name: &str, src: &str, f: &dyn Fn(&str)| {
        fuzz(name, src.as_bytes(), 400, |b| f(&String::from_utf8_lossy(b)));
    };
    run("cameras.txt", &cams, &|s| drop(colmap::parse_cameras_text(s, &l)));
    run("images.txt", &imgs, &|s| drop(colmap::parse_images_text(s, &l)));
    run("points3D.txt", &pts, &|s| drop(colmap::parse_points3d_text(s, &l)));
    run("re10k", &re, &|s| drop(re10k::parse_re10k(s, &l)));
    run("cam.txt", cam, &|s| drop(cam_txt::parse_cam_txt(s)));
    run("pincam", "256 192 211.5 211.6 127.25 95.75\n", &|s| drop(pincam::parse_pincam(s, &l)));
    run("traj", "1.0 0.1 0.2 0.3 1 2 3\n2.0 0 0 0 4 5 6\n", &|s| drop(traj::parse_traj(s, &l)));
}

#[test]
fn file_parsers_survive_mutations() {
    let l = limits();
    let dir = tempfile::tempdir().unwrap();
    for f in ["deflate.npz", "stored.npz"] {
        fuzz(f, &fx(f), 150, |b| {
            with_file(dir.path(), f, b, |p| {
                if let Ok(mut z) = geloc_ingest::formats::npz::Npz::open(p, &l) {
                    for k in z.keys().to_vec() {
                        drop(z.array(&k));
                    }
                }
            })
        });
    }
    for f in ["depth_chunked_gzip.h5", "depth_contiguous.h5"] {
        fuzz(f, &fx(f), 150, |b| {
            with_file(dir.path(), f, b, |p| drop(hdf5::read_megadepth_depth(p, &l)))
        });
    }
}
