//! The codec-only bound of `geloc ingest` on one dataset root (scripts/bench_ingest.sh).
//!
//! Given the dataset root and the view store `geloc ingest` wrote from it, this does only the
//! codec work that ingest cannot avoid, with the same codecs, and reports views per second:
//!
//! * inputs: every depth-like file under the root is read and decoded (16-bit and 8-bit grey
//!   PNG: depth and masks; EXR; MegaDepth HDF5; PFM; `.float3`; `.npy`); colour images are
//!   read (their bytes are stored untouched) and decoded only when the stored image differs
//!   from the source bytes (a rotated image); TFRecord segments are read and the images in
//!   them (undistorted at ingest) decoded and encoded again at their stored size;
//! * outputs: the stored depth of every view is zstd-compressed at the store's level, and the
//!   re-encoded images are encoded again in the stored encoding (PNG, or JPEG at quality 95).
//!
//! Camera parsing, convention arithmetic, checksums, shard writing and fsyncs are left out:
//! they are what ingest adds on top. The work list is built before the clock starts; the
//! timed part reads the files from disk (as ingest does) in a rayon pool of `--threads`.
//!
//! Usage: `codec_bound --root DIR --store DIR [--threads N] [--runs R]`; prints one line
//! `views=<n> median_s=<t> views_per_s=<v>` (median over R runs, default 3).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::time::Instant;

use geloc_ingest::formats::{exr, float3, hdf5, npy, pfm, png16};
use geloc_ingest::store::rgb::{decode_rgb8, encode_jpeg, encode_png};
use geloc_ingest::store::{RgbEncoding, ViewStoreReader, DEPTH_ZSTD_LEVEL};
use geloc_ingest::Limits;
use rayon::prelude::*;

enum Work {
    /// A depth / mask / container file to read and decode.
    Input(PathBuf),
    /// A stored image to re-create from its source: (source, stored encoding).
    Reencode(PathBuf, RgbEncoding),
    /// A source image stored untouched: read only.
    Read(PathBuf),
    /// An image inside a container (Waymo's TFRecord JPEGs, undistorted at ingest): decode
    /// an image of that size (the stored one) and encode it again.
    ReencodeBytes(Vec<u8>, RgbEncoding),
    /// A stored depth map (f32 little-endian bytes) to compress.
    Depth(Vec<u8>),
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    for p in v {
        if p.file_name().is_some_and(|n| n == "_geloc_ground_truth") {
            continue;
        }
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn is_grey_png(bytes: &[u8]) -> bool {
    // IHDR colour type byte: 0 = greyscale.
    bytes.len() > 25 && bytes.starts_with(b"\x89PNG") && bytes[25] == 0
}

fn do_work(w: &Work, limits: &Limits) -> usize {
    match w {
        Work::Input(p) => {
            let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
            match ext {
                "png" => {
                    let b = std::fs::read(p).unwrap();
                    if is_grey_png(&b) {
                        match png16::decode_png16(&b, limits) {
                            Ok(g) => g.data.len(),
                            // 8-bit masks: decode through the image crate.
                            Err(_) => {
                                image::load_from_memory(&b).map(|i| i.width() as usize).unwrap_or(0)
                            }
                        }
                    } else {
                        b.len()
                    }
                }
                "exr" => exr::read_exr_depth(p, limits).map(|d| d.data.len()).unwrap_or(0),
                "h5" => hdf5::read_megadepth_depth(p, limits).map(|d| d.data.len()).unwrap_or(0),
                "pfm" => pfm::read_pfm(p, limits).map(|d| d.data.len()).unwrap_or(0),
                "float3" => float3::read_float3(p, limits).map(|d| d.data.len()).unwrap_or(0),
                "npy" => npy::read_npy(p, limits).map(|d| d.len()).unwrap_or(0),
                _ => std::fs::read(p).map(|b| b.len()).unwrap_or(0),
            }
        }
        Work::Read(p) => std::fs::read(p).map(|b| b.len()).unwrap_or(0),
        Work::Reencode(p, enc) => {
            let b = std::fs::read(p).unwrap();
            let src = if b.starts_with(b"\x89PNG") { RgbEncoding::Png } else { RgbEncoding::Jpeg };
            let img = decode_rgb8(&b, src, u64::MAX).unwrap();
            match enc {
                RgbEncoding::Png => encode_png(&img).unwrap().len(),
                RgbEncoding::Jpeg => encode_jpeg(&img, 95).unwrap().len(),
            }
        }
        Work::ReencodeBytes(b, enc) => {
            let img = decode_rgb8(b, *enc, u64::MAX).unwrap();
            match enc {
                RgbEncoding::Png => encode_png(&img).unwrap().len(),
                RgbEncoding::Jpeg => encode_jpeg(&img, 95).unwrap().len(),
            }
        }
        Work::Depth(raw) => zstd::bulk::compress(raw, DEPTH_ZSTD_LEVEL).unwrap().len(),
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut root, mut store, mut threads, mut runs) = (None, None, 0usize, 3usize);
    while let Some(a) = args.next() {
        let v = args.next().expect("option value");
        match a.as_str() {
            "--root" => root = Some(PathBuf::from(v)),
            "--store" => store = Some(PathBuf::from(v)),
            "--threads" => threads = v.parse().expect("--threads N"),
            "--runs" => runs = v.parse().expect("--runs R"),
            _ => panic!("unknown option {a}"),
        }
    }
    let (root, store) = (root.expect("--root"), store.expect("--store"));
    let limits = Limits::default();
    let reader = ViewStoreReader::open(&store).unwrap();
    let mut work = Vec::new();
    let mut sources = std::collections::BTreeSet::new();
    let mut views = 0usize;
    for v in reader.iter() {
        let v = v.unwrap();
        views += 1;
        let src = root.join(&v.source);
        sources.insert(src.clone());
        let is_image = src.extension().is_some_and(|e| {
            let e = e.to_string_lossy().to_ascii_lowercase();
            matches!(e.as_str(), "jpg" | "jpeg" | "png")
        });
        if is_image {
            if std::fs::read(&src).is_ok_and(|b| b == v.rgb) {
                work.push(Work::Read(src));
            } else {
                work.push(Work::Reencode(src, v.rgb_encoding));
            }
        } else {
            work.push(Work::ReencodeBytes(v.rgb.clone(), v.rgb_encoding));
        }
        if let Some(d) = &v.depth {
            work.push(Work::Depth(d.data().iter().flat_map(|x| x.to_le_bytes()).collect()));
        }
    }
    let mut files = Vec::new();
    walk(&root, &mut files);
    for f in files {
        let container = f.extension().is_some_and(|e| e == "tfrecord");
        if sources.contains(&f) && !container {
            continue;
        }
        let ext = f.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let input = match ext.as_str() {
            "exr" | "h5" | "pfm" | "float3" | "npy" | "tfrecord" => true,
            "png" => std::fs::read(&f).is_ok_and(|b| is_grey_png(&b)),
            _ => false,
        };
        if input {
            work.push(Work::Input(f));
        }
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut times = Vec::new();
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let n: usize = pool.install(|| work.par_iter().map(|w| do_work(w, &limits)).sum());
        times.push(t.elapsed().as_secs_f64());
        assert!(n > 0 || views == 0);
    }
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    println!("views={views} median_s={med:.6} views_per_s={:.1}", views as f64 / med);
}
