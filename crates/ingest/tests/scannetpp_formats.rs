#![allow(clippy::unwrap_used, clippy::expect_used)]
//! ScanNet++ building blocks: the PLY reader (against files written by numpy and as plain
//! text, tests/fixtures/make_scannetpp_fixtures.py), the `depth.bin` reader (zlib raw deflate
//! and python-lz4 blocks written by the same script), the depth rasteriser and the fisheye
//! undistortion maths, with bad input.

use std::path::PathBuf;

use geloc_core::{Intrinsics, WorldFromCam};
use geloc_ingest::formats::depth_bin::{
    parse_depth_bin, read_depth_bin, DepthBinEncoding, FrameEncoding,
};
use geloc_ingest::formats::ply::{parse_ply, read_ply};
use geloc_ingest::raster::{render_depth, RasterCamera, RasterError};
use geloc_ingest::undistort::{pinhole_for_fisheye, Fisheye, UndistortMap};
use geloc_ingest::{ErrorKind, Limits};
use nalgebra::Vector3;

fn fx(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

// ---------------------------------------------------------------- PLY

#[test]
fn ply_from_numpy_and_ascii_writers() {
    for f in ["mesh_numpy_le.ply", "mesh_ascii.ply"] {
        let m = read_ply(&fx(f), &Limits::default()).unwrap();
        assert_eq!(m.vertices.len(), 6, "{f}");
        for (i, v) in m.vertices.iter().enumerate() {
            let i = i as f64;
            assert_eq!(*v, [i * 0.5, i * i * 0.25, 1.0 + i], "{f} vertex {i}");
        }
        let c = m.colors.as_ref().unwrap();
        for (i, rgb) in c.iter().enumerate() {
            assert_eq!(*rgb, [10 * i as u8, 20 * i as u8, 255 - i as u8], "{f}");
        }
        // The quad [2, 3, 4, 5] is fan-triangulated; the edge element is skipped.
        assert_eq!(m.faces, vec![[0, 1, 2], [2, 3, 4], [2, 4, 5], [5, 4, 1]], "{f}");
    }
}

fn tri_ply_le(nverts: u32, nfaces: u32, index: i32) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {nverts}\nproperty float x\n\
         property float y\nproperty float z\nelement face {nfaces}\n\
         property list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    for i in 0..3 {
        for v in [i as f32, 0.5, 2.0] {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b.push(3);
    for v in [0, 1, index] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

#[test]
fn ply_bad_input() {
    let l = Limits::default();
    let good = tri_ply_le(3, 1, 2);
    let m = parse_ply(&good, &l).unwrap();
    assert_eq!(m.faces, vec![[0, 1, 2]]);
    // Truncated anywhere: an error, never a panic.
    for cut in [0, 3, 20, good.len() / 2, good.len() - 1] {
        assert!(parse_ply(&good[..cut], &l).is_err(), "cut {cut}");
    }
    // Face index out of range (and negative).
    let e = parse_ply(&tri_ply_le(3, 1, 3), &l).unwrap_err();
    assert!(e.to_string().contains("out of range"), "{e}");
    assert!(parse_ply(&tri_ply_le(3, 1, -1), &l).is_err());
    // Huge declared counts are refused before any allocation.
    for (nv, nf) in [(u32::MAX, 1), (3, u32::MAX), (2_000_000_000, 1)] {
        let e = parse_ply(&tri_ply_le(nv, nf, 2), &l).unwrap_err();
        assert!(matches!(e, ErrorKind::Invalid(_) | ErrorKind::TooLarge { .. }), "{e}");
    }
    let ascii = "ply\nformat ascii 1.0\nelement vertex 99999999999\nproperty float x\n\
                 property float y\nproperty float z\nend_header\n0 0 0\n";
    assert!(parse_ply(ascii.as_bytes(), &l).is_err());
    // Bad magic, unknown format, list with a float count type, degenerate face.
    assert!(matches!(parse_ply(b"plx\n", &l), Err(ErrorKind::BadMagic { .. })));
    assert!(parse_ply(b"ply\nformat binary_middle_endian 1.0\nend_header\n", &l).is_err());
    let s = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
             property float z\nelement face 1\nproperty list float int vertex_indices\n\
             end_header\n0 0 0\n1 0\n";
    assert!(parse_ply(s.as_bytes(), &l).is_err());
    let s = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
             property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
             end_header\n0 0 0\n1 1 1\n2 0 1\n";
    assert!(parse_ply(s.as_bytes(), &l).unwrap_err().to_string().contains("< 3"));
    // File-level errors name the file.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("broken_mesh.ply");
    std::fs::write(&p, &good[..good.len() - 5]).unwrap();
    let e = read_ply(&p, &l).unwrap_err();
    assert!(e.to_string().contains("broken_mesh.ply"), "{e}");
}

// ---------------------------------------------------------------- depth.bin

/// The generator's depth (see make_scannetpp_fixtures.py), as float32 metres.
fn fixture_depth(k: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(192 * 256);
    for r in 0..192usize {
        for c in 0..256usize {
            let d = (0.5 + 0.001 * r as f64 + 0.002 * c as f64 + 0.1 * k as f64) as f32;
            v.push(if (r * c + k) % 11 == 0 { 0.0 } else { d });
        }
    }
    v
}

#[test]
fn depth_bin_both_encodings() {
    let l = Limits::default();
    let whole = read_depth_bin(&fx("depth_whole.bin"), &[0, 2, 7], &l).unwrap();
    assert_eq!(whole.encoding, DepthBinEncoding::WholeDeflateF32);
    assert_eq!(whole.frame_count, 3);
    assert_eq!(whole.frames.keys().copied().collect::<Vec<_>>(), vec![0, 2]);
    for (k, (_, d)) in &whole.frames {
        assert_eq!(d, &fixture_depth(*k), "whole-file frame {k} is exact float32");
    }
    let per = read_depth_bin(&fx("depth_frames.bin"), &[0, 1, 2], &l).unwrap();
    assert_eq!(per.encoding, DepthBinEncoding::PerFrame);
    assert_eq!(per.frame_count, 3);
    let mut max_mm = 0.0f64;
    for (k, (enc, d)) in &per.frames {
        let want = fixture_depth(*k);
        if *k == 1 {
            assert_eq!(*enc, FrameEncoding::DeflateF32M);
            assert_eq!(d, &want);
        } else {
            assert_eq!(*enc, FrameEncoding::Lz4U16Mm);
            for (a, b) in d.iter().zip(&want) {
                assert_eq!(*a == 0.0, *b == 0.0);
                max_mm = max_mm.max(f64::from((a - b).abs()) * 1000.0);
            }
        }
    }
    println!("depth.bin lz4 uint16 mm frames: max |error| vs the generator = {max_mm:.4} mm");
    assert!(max_mm <= 0.5 + 1e-3, "{max_mm}");
}

#[test]
fn depth_bin_bad_input() {
    let l = Limits::default();
    let whole = std::fs::read(fx("depth_whole.bin")).unwrap();
    let per = std::fs::read(fx("depth_frames.bin")).unwrap();
    // Truncated whole-file stream and truncated per-frame file.
    for cut in [1, whole.len() / 2, whole.len() - 3] {
        assert!(parse_depth_bin(&whole[..cut], &[0], &l).is_err(), "whole cut {cut}");
    }
    assert!(parse_depth_bin(&per[..per.len() - 7], &[0, 1, 2], &l).is_err());
    // Wrong size: a deflate stream of 1.5 frames; an LZ4 frame of the wrong pixel count.
    let mut z = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut z, &vec![0u8; 192 * 256 * 6]).unwrap();
    let e = parse_depth_bin(&z.finish().unwrap(), &[0], &l).unwrap_err();
    assert!(e.to_string().contains("not a multiple"), "{e}");
    // One LZ4 block of 10 literal bytes: neither 256x192 uint16 nor deflate.
    let mut bad = 11u32.to_le_bytes().to_vec();
    bad.push(0xa0);
    bad.extend_from_slice(&[7u8; 10]);
    let e = parse_depth_bin(&bad, &[0], &l).unwrap_err();
    assert!(e.to_string().contains("neither an LZ4"), "{e}");
    assert!(parse_depth_bin(&[], &[0], &l).is_err());
    // The frame-count limit applies.
    let tiny = Limits { max_items: 2, ..l };
    assert!(parse_depth_bin(&per, &[0], &tiny).is_err());
    assert!(parse_depth_bin(&whole, &[0], &tiny).is_err());
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("depth.bin");
    std::fs::write(&p, &whole[..100]).unwrap();
    assert!(read_depth_bin(&p, &[0], &l).unwrap_err().to_string().contains("depth.bin"));
}

// ---------------------------------------------------------------- rasteriser

fn cam(w: usize, h: usize, f: f64) -> RasterCamera {
    RasterCamera {
        intrinsics: Intrinsics::new(f, f, (w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0).unwrap(),
        world_from_cam: WorldFromCam::identity(),
        width: w,
        height: h,
        znear: 0.05,
        zfar: 20.0,
    }
}

/// Ray-triangle hit (Moller-Trumbore) of the pixel-centre ray of (u, v): its z, if any.
fn ray_z(c: &RasterCamera, tri: &[[f64; 3]; 3], u: f64, v: f64) -> Option<(f64, f64)> {
    let k = c.intrinsics;
    let d = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    let [a, b, cc] = tri.map(|p| Vector3::new(p[0], p[1], p[2]));
    let (e1, e2) = (b - a, cc - a);
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    let s = -a;
    let bu = s.dot(&p) / det;
    let q = s.cross(&e1);
    let bv = d.dot(&q) / det;
    let t = e2.dot(&q) / det;
    let margin = bu.min(bv).min(1.0 - bu - bv);
    (margin >= 0.0 && t > 0.0).then_some((t, margin))
}

#[test]
fn raster_single_slanted_triangle_exact_at_pixel_centres() {
    let c = cam(64, 48, 40.0);
    // A slanted triangle (z varies with x and y), partly off-screen.
    let tri = [[-1.0, -0.8, 2.0], [1.4, -0.5, 3.5], [-0.2, 1.1, 2.6]];
    let d = render_depth(&tri, &[[0, 1, 2]], &c).unwrap();
    let (mut covered, mut max_rel) = (0, 0.0f64);
    for v in 0..c.height {
        for u in 0..c.width {
            let z = f64::from(d[v * c.width + u]);
            match ray_z(&c, &tri, u as f64, v as f64) {
                Some((t, margin)) => {
                    if margin > 1e-9 {
                        assert!(z > 0.0, "({u},{v}) should be covered");
                    }
                    if z > 0.0 {
                        covered += 1;
                        max_rel = max_rel.max((z - t).abs() / t);
                    }
                }
                None => assert_eq!(z, 0.0, "({u},{v}) should be empty"),
            }
        }
    }
    println!("raster single triangle: {covered} px covered, max rel z error {max_rel:.2e}");
    assert!(covered > 300);
    assert!(max_rel < 1e-6, "{max_rel}"); // f32 output
                                          // Back faces are drawn: the reversed winding gives the same image.
    assert_eq!(render_depth(&tri, &[[0, 2, 1]], &c).unwrap(), d);
}

#[test]
fn raster_zbuffer_nearest_wins_and_near_clipping() {
    let c = cam(32, 32, 30.0);
    let verts = [
        [-1.0, -1.0, 2.0],
        [1.0, -1.0, 2.0],
        [0.0, 1.0, 2.0],
        [-1.0, -1.0, 3.0],
        [1.0, -1.0, 3.0],
        [0.0, 1.0, 3.0],
    ];
    let a = render_depth(&verts, &[[0, 1, 2], [3, 4, 5]], &c).unwrap();
    let b = render_depth(&verts, &[[3, 4, 5], [0, 1, 2]], &c).unwrap();
    assert_eq!(a, b, "order-independent");
    assert!(a.contains(&2.0));
    assert!(a.iter().all(|&z| z == 0.0 || z == 2.0), "the nearer triangle hides the far one");
    // A floor triangle reaching behind the camera: clipped at znear, exact in front.
    let floor = [[-5.0, 1.0, -3.0], [5.0, 1.0, -3.0], [0.0, 1.0, 30.0]];
    let d = render_depth(&floor, &[[0, 1, 2]], &c).unwrap();
    let k = c.intrinsics;
    let mut n = 0;
    for v in 0..32 {
        for u in 0..32 {
            let z = f64::from(d[v * 32 + u]);
            if z > 0.0 {
                n += 1;
                let expect = k.fy / (v as f64 - k.cy); // y = 1 plane: z = fy / (v - cy)
                assert!((z - expect).abs() < 1e-5 * expect, "({u},{v}) {z} vs {expect}");
                assert!(z <= 20.0);
            }
        }
    }
    assert!(n > 100, "{n}");
    // Bad arguments.
    assert!(matches!(
        render_depth(&verts, &[[0, 1, 6]], &c),
        Err(RasterError::IndexOutOfRange { index: 6, .. })
    ));
    assert!(render_depth(&verts, &[], &RasterCamera { znear: 0.0, ..c }).is_err());
}

#[test]
fn raster_is_deterministic_across_thread_counts() {
    let c = cam(96, 80, 50.0);
    let mut verts = Vec::new();
    let mut faces = Vec::new();
    for i in 0..200u32 {
        let f = f64::from(i);
        let (x, y, z) = ((f * 0.37).sin(), (f * 0.91).cos() * 0.8, 2.0 + (f * 0.13).sin());
        verts.extend([[x, y, z], [x + 0.3, y + 0.05, z + 0.2], [x + 0.1, y + 0.35, z - 0.1]]);
        faces.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let a = one.install(|| render_depth(&verts, &faces, &c).unwrap());
    let many = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
    let b = many.install(|| render_depth(&verts, &faces, &c).unwrap());
    assert_eq!(a, b);
}

// ---------------------------------------------------------------- fisheye

fn fisheye() -> Fisheye {
    Fisheye { fx: 150.0, fy: 148.0, cx: 119.3, cy: 80.2, k: [0.05, -0.01, 0.004, -0.0005] }
}

#[test]
fn fisheye_inverse_and_new_camera_matrix() {
    let f = fisheye();
    let mut worst = 0.0f64;
    for &(u, v) in &[(0.0, 0.0), (239.0, 159.0), (119.3, 80.2), (30.0, 140.0), (200.5, 10.25)] {
        let (a, b) = f.unproject_normalized(u, v).unwrap();
        let (u2, v2) = f.project_normalized(a, b);
        worst = worst.max((u2 - u).hypot(v2 - v));
    }
    println!("fisheye project(unproject(px)) max error {worst:.2e} px");
    assert!(worst < 1e-9);
    // Balance 0: the pinhole image stays (almost) inside the fisheye image; principal point at
    // the pixel-centre image centre; the aspect ratio fx / fy is kept.
    let k = pinhole_for_fisheye(&f, 240, 160).unwrap();
    assert_eq!((k.cx, k.cy), (119.5, 79.5));
    assert!((k.fx / k.fy - f.fx / f.fy).abs() < 1e-12);
    let map = UndistortMap::new(&f, &k, 240, 160);
    let cover = map.coverage_mask();
    let outside = cover.iter().filter(|&&m| m == 0).count();
    println!(
        "balance-0 pinhole fx {:.4} fy {:.4}: {outside} of {} px outside",
        k.fx,
        k.fy,
        240 * 160
    );
    // The edge midpoints map to the border: the four border midpoint rows are nearly all in.
    assert!(outside < 240 * 160 / 20, "{outside}");
    // Remap of a constant image stays constant inside; the mask of an all-valid image too.
    let img = vec![77u8; 240 * 160 * 3];
    let out = map.remap_u8(&img, 3).unwrap();
    for (i, px) in out.chunks(3).enumerate() {
        assert!(px == [77, 77, 77] || cover[i] == 0);
    }
    assert_eq!(map.remap_mask(&vec![255u8; 240 * 160]).unwrap(), cover);
    assert!(map.remap_u8(&img[..10], 3).is_err());
    let mut bad = f;
    bad.fx = f64::NAN;
    assert!(pinhole_for_fisheye(&bad, 240, 160).is_err());
}

#[test]
fn nearest_resize_takes_the_pixel_centre_aligned_source_pixel() {
    use geloc_ingest::adapters::scannetpp::nearest_resize;
    // Upsampling by integer and non-integer ratios (rows repeat), identity and downsampling.
    for (s, d) in [((4, 3), (8, 6)), ((5, 3), (13, 8)), ((4, 3), (4, 3)), ((9, 7), (4, 3))] {
        let ((sw, sh), (w, h)) = (s, d);
        let src: Vec<f32> = (0..sw * sh).map(|i| i as f32 * 1.5 + 0.25).collect();
        let out = nearest_resize(&src, s, d);
        assert_eq!(out.len(), w * h);
        for v in 0..h {
            for u in 0..w {
                let x = (((u as f64 + 0.5) * sw as f64 / w as f64).floor() as usize).min(sw - 1);
                let y = (((v as f64 + 0.5) * sh as f64 / h as f64).floor() as usize).min(sh - 1);
                assert_eq!(out[v * w + u].to_bits(), src[y * sw + x].to_bits(), "{s:?}->{d:?}");
            }
        }
    }
}
