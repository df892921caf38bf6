//! The codec-only bound of `geloc ingest` on one dataset root (scripts/bench_ingest.sh).
//!
//! Given the dataset root and the view store `geloc ingest` wrote from it, this does only the
//! codec work that ingest cannot avoid, with the same codecs, and reports views per second:
//!
//! * inputs: every depth-like file under the root is read and decoded with ingest's own
//!   decoders (16-bit grey PNG: depth; 8-bit grey PNG: masks; EXR; MegaDepth HDF5; PFM;
//!   `.float3`; `.npy`; ScanNet++ `depth.bin`, only the frames of the stored iPhone views, as
//!   ingest decodes only the frames it uses, and mesh PLY; CO3D `.jgz` gunzipped); Waymo
//!   TFRecord segments are read frame by frame (protobuf) and their first-return range images
//!   and range-image poses inflated; colour images are read (their bytes are stored
//!   untouched) and decoded only when the stored image differs from the source bytes (a
//!   rotated or undistorted image), then encoded again in the stored encoding (PNG, or JPEG
//!   at quality 95) at the stored size;
//! * outputs: the stored depth of every view is zstd-compressed at the store's level (one
//!   reused context per thread, as the store writer does).
//!
//! With `--inputs FILE` (one absolute path per line: the files an ingest run opened, as
//! scripts/bench_ingest.sh collects them with strace) only those files count as inputs, so
//! files of the layout that ingest never reads (e.g. CO3D's foreground masks) are not
//! decoded; without it every depth-like file under the root is.
//!
//! Camera parsing, convention arithmetic, lidar projection, undistortion, mesh rasterising,
//! checksums, shard writing and fsyncs are left out: they are what ingest adds on top. The
//! work list is built before the clock starts; the timed part reads the files from disk (as
//! ingest does) in a rayon pool of `--threads`.
//!
//! Usage: `codec_bound --root DIR --store DIR [--threads N] [--runs R] [--inputs FILE]`;
//! prints one line `views=<n> median_s=<t> cpu_s=<c> views_per_s=<v> user_s=<u> sys_s=<s>`:
//! medians over R runs (default 3) of the wall time and of the process CPU time (user +
//! system of every thread, from `/proc/self/task/*/schedstat`; robust to other load on the
//! machine) of the timed part, and of its user and system shares (`getrusage`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

use geloc_ingest::formats::{depth_bin, exr, float3, hdf5, npy, pfm, ply, png16, waymo_proto};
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
    /// An image inside a container that ingest re-encoded (Waymo's distorted TFRecord JPEGs,
    /// undistorted at ingest): decode an image of that size (the stored one) and encode it
    /// again.
    ReencodeBytes(Vec<u8>, RgbEncoding),
    /// A stored depth map (f32 little-endian bytes) to compress.
    Depth(Vec<u8>),
    /// A ScanNet++ `depth.bin` and the frames of it to decode (those of the stored views).
    DepthBin(PathBuf, Vec<usize>),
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

/// Waymo: every frame's protobuf, and the first-return range images (and their per-pixel
/// poses) that ingest inflates.
fn tfrecord_work(p: &Path, limits: &Limits) -> usize {
    let frames = waymo_proto::read_frames(p, limits).unwrap();
    let mut n = 0;
    for f in &frames {
        for ri in f.lasers.iter().filter_map(|l| l.ri_return1.as_ref()) {
            let compressed = [&ri.range_image_compressed, &ri.range_image_pose_compressed];
            for b in compressed.into_iter().flatten().filter(|b| !b.is_empty()) {
                n += waymo_proto::decompress_matrix_float(b, limits).unwrap().1.len();
            }
        }
    }
    n.max(frames.len())
}

/// `<scene>/iphone/depth.bin` of a ScanNet++ iPhone image `<scene>/iphone/rgb/<frame>.jpg`.
fn iphone_depth_bin(src: &Path) -> Option<PathBuf> {
    let rgb = src.parent()?;
    let iphone = rgb.parent()?;
    let named = |p: &Path, n: &str| p.file_name().is_some_and(|f| f == n);
    (named(rgb, "rgb") && named(iphone, "iphone")).then(|| iphone.join("depth.bin"))
}

/// A container file's bytes and the offsets of its first two bytes' pairs that can start an
/// image (JPEG `ff d8`).
struct Container {
    bytes: Vec<u8>,
    starts: Vec<usize>,
}

impl Container {
    fn read(p: &Path) -> Self {
        let bytes = std::fs::read(p).unwrap();
        let starts = bytes.windows(2).enumerate().filter(|(_, w)| w == b"\xff\xd8").map(|x| x.0);
        let starts = starts.collect();
        Container { bytes, starts }
    }

    /// Whether `needle` (an encoded image) occurs in the file.
    fn contains(&self, needle: &[u8]) -> bool {
        self.starts.iter().any(|&i| self.bytes.get(i..i + needle.len()) == Some(needle))
    }
}

/// One item of codec work (not inlined, so that `valgrind --tool=callgrind
/// --toggle-collect='codec_bound::do_work'` counts exactly the timed work).
#[inline(never)]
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
                "ply" => ply::read_ply(p, limits).map(|m| m.vertices.len()).unwrap_or(0),
                "jgz" => {
                    let b = std::fs::read(p).unwrap();
                    let mut json = Vec::new();
                    flate2::read::MultiGzDecoder::new(b.as_slice()).read_to_end(&mut json).unwrap();
                    json.len()
                }
                "tfrecord" => tfrecord_work(p, limits),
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
        Work::Depth(raw) => compress_depth(raw).len(),
        Work::DepthBin(p, frames) => {
            depth_bin::read_depth_bin(p, frames, limits).unwrap().frames.len()
        }
    }
}

/// `zstd::bulk::compress(raw, DEPTH_ZSTD_LEVEL)` through one context per thread, as the store
/// writer compresses (geloc-shard keeps a context per thread; a fresh one per call would add
/// its allocation and table clearing to the bound).
fn compress_depth(raw: &[u8]) -> Vec<u8> {
    thread_local! {
        static CTX: std::cell::RefCell<zstd::bulk::Compressor<'static>> =
            std::cell::RefCell::new(zstd::bulk::Compressor::new(DEPTH_ZSTD_LEVEL).unwrap());
    }
    CTX.with(|c| c.borrow_mut().compress(raw).unwrap())
}

/// CPU time (s) consumed so far by every live thread of this process (Linux
/// `/proc/self/task/<tid>/schedstat`, first field in ns); 0 where it is unavailable.
fn process_cpu_s() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return 0.0 };
    let mut ns = 0u64;
    for t in tasks.flatten() {
        let stat = std::fs::read_to_string(t.path().join("schedstat")).unwrap_or_default();
        ns += stat.split_whitespace().next().and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    }
    ns as f64 * 1e-9
}

fn main() {
    // The same allocator settings as ingest, so that both measure the same allocator.
    geloc_ingest::alloc::tune_allocator();
    let mut args = std::env::args().skip(1);
    let (mut root, mut store, mut threads, mut runs) = (None, None, 0usize, 3usize);
    let mut inputs: Option<BTreeSet<PathBuf>> = None;
    while let Some(a) = args.next() {
        let v = args.next().expect("option value");
        match a.as_str() {
            "--root" => root = Some(PathBuf::from(v)),
            "--store" => store = Some(PathBuf::from(v)),
            "--threads" => threads = v.parse().expect("--threads N"),
            "--runs" => runs = v.parse().expect("--runs R"),
            "--inputs" => {
                let text = std::fs::read_to_string(&v).expect("--inputs FILE");
                inputs = Some(text.lines().filter(|l| !l.is_empty()).map(PathBuf::from).collect());
            }
            _ => panic!("unknown option {a}"),
        }
    }
    let (root, store) = (root.expect("--root"), store.expect("--store"));
    let limits = Limits::default();
    let reader = ViewStoreReader::open(&store).unwrap();
    let mut work = Vec::new();
    let mut sources = BTreeSet::new();
    let mut containers: BTreeMap<PathBuf, Container> = BTreeMap::new();
    let mut views = 0usize;
    // ScanNet++ iPhone views: per `iphone/depth.bin`, the video frames that were stored (the
    // only frames of the file that ingest decodes; it skips the others' compressed bytes).
    let mut bin_frames: BTreeMap<PathBuf, BTreeSet<usize>> = BTreeMap::new();
    for v in reader.iter() {
        let v = v.unwrap();
        views += 1;
        let src = root.join(&v.source);
        sources.insert(src.clone());
        if let Some(bin) = iphone_depth_bin(&src) {
            let stem = src.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            let index = stem.strip_prefix("frame_").and_then(|d| d.parse::<usize>().ok());
            bin_frames.entry(bin).or_default().extend(index);
        }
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
            // An image inside a container file (read and decoded as an input below): only
            // images that ingest re-encoded cost codec work of their own.
            let c = containers.entry(src.clone()).or_insert_with(|| Container::read(&src));
            if !c.contains(&v.rgb) {
                work.push(Work::ReencodeBytes(v.rgb.clone(), v.rgb_encoding));
            }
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
        if inputs.as_ref().is_some_and(|i| !i.contains(&f)) {
            continue;
        }
        let ext = f.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let input = match ext.as_str() {
            "exr" | "h5" | "pfm" | "float3" | "npy" | "tfrecord" | "ply" | "jgz" => true,
            "png" => std::fs::read(&f).is_ok_and(|b| is_grey_png(&b)),
            "bin" => {
                let b = std::fs::read(&f).unwrap();
                if depth_bin::parse_depth_bin(&b, &[], &limits).is_ok() {
                    let frames = bin_frames.get(&f).map(|s| s.iter().copied().collect());
                    work.push(Work::DepthBin(f.clone(), frames.unwrap_or_default()));
                }
                false
            }
            _ => false,
        };
        if input {
            work.push(Work::Input(f));
        }
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    // Start the pool's threads before the first measurement.
    pool.install(|| (0..64).into_par_iter().for_each(|_| {}));
    let (mut times, mut cpus, mut users, mut syss) = (Vec::new(), Vec::new(), vec![], vec![]);
    for _ in 0..runs.max(1) {
        let (t, c, (u, s)) = (Instant::now(), process_cpu_s(), user_sys_s());
        let n: usize = pool.install(|| work.par_iter().map(|w| do_work(w, &limits)).sum());
        times.push(t.elapsed().as_secs_f64());
        cpus.push(process_cpu_s() - c);
        let (u2, s2) = user_sys_s();
        users.push(u2 - u);
        syss.push(s2 - s);
        assert!(n > 0 || views == 0);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (med, cpu, user, sys) = (median(times), median(cpus), median(users), median(syss));
    println!(
        "views={views} median_s={med:.6} cpu_s={cpu:.6} views_per_s={:.1} user_s={user:.6} \
         sys_s={sys:.6}",
        views as f64 / med
    );
}

/// User and system CPU time (s) of the process so far (`getrusage`, microseconds).
fn user_sys_s() -> (f64, f64) {
    // SAFETY: `getrusage` only writes the `rusage` struct it is given, which is a valid,
    // zero-initialised `libc::rusage` owned by this frame.
    #[allow(unsafe_code)]
    let ru = unsafe {
        let mut ru: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut ru);
        ru
    };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (s(ru.ru_utime), s(ru.ru_stime))
}
