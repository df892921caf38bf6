//! The ScanNet++ DSLR stream and scan mesh (scannetpp `common/scene_release.py`, datasets.md
//! §2.1), written by [`super::scannetpp::ScannetPp`]:
//!
//! ```text
//! <scene>/dslr/resized_images/DSC%05d.JPG         fisheye-distorted RGB (JPEG)
//! <scene>/dslr/resized_anon_masks/DSC%05d.png     8-bit: 255 valid, 0 anonymised
//! <scene>/dslr/colmap/{cameras,images,points3D}.txt   one OPENCV_FISHEYE camera
//! <scene>/scans/mesh_aligned_0.05.ply             binary little-endian triangle mesh
//! ```
//!
//! Forward model written here (from OpenCV's `cv::fisheye` documentation, independent of the
//! ingest adapter): a camera-frame direction `(a, b, 1)` has `theta = atan(hypot(a, b))`,
//! `theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)` and lands at
//! `u = fx (theta_d / r) a + cx`. Each distorted pixel centre is rendered by inverting that
//! (Newton on `theta`) and casting the exact ray with `Scene::cast`, shaded as `geloc-synth`
//! shades its frames ([`shade`]). COLMAP stores `cx + 0.5, cy + 0.5` (pixel-edge origin).
//!
//! Ground truth is what the adapter must deliver: the undistorted pinhole camera OpenCV's
//! `estimateNewCameraMatrixForUndistortRectify(balance = 0)` gives (focal length), with the
//! principal point at the pixel-centre image centre `((W-1)/2, (H-1)/2)`, and the exact
//! analytic z-depth through each of its pixel centres, 0 where the pixel maps outside the
//! fisheye image or where the bilinearly resampled mask is below 255 (an anonymised tap
//! weighs more than 1/510, the rounding of an 8-bit remap).
//!
//! The mesh: every quad as 2 triangles, every box as 12, every sphere as an icosphere
//! ([`ICOSPHERE_LEVEL`] subdivisions, vertices on the sphere), vertex colour = the object's
//! texture colour at uv (0, 0).

use std::path::Path;

use geloc_synth::primitives::{Ray, Shape};
use geloc_synth::Scene;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::common::{
    cam_from_world_rt, jpeg_rgb, m4, png_gray8, quat_from_rot, write, write_gt_depth, GtFrame,
};
use crate::LayoutError;

/// DSLR image size written for a spec width `w`: `w x floor(2 w / 3)` (the real
/// `resized_images` are 1752 x 1168, also 3:2).
pub fn dslr_size(w: usize) -> (usize, usize) {
    (w, (2 * w / 3).max(1))
}
/// Sphere tessellation level of the mesh.
pub const ICOSPHERE_LEVEL: usize = 3;
/// Ambient and diffuse weights of geloc-synth's shading (crates/synth/src/render.rs).
const AMBIENT: f64 = 0.35;
const DIFFUSE: f64 = 0.65;

/// The synthetic DSLR fisheye camera: `[fx, fy, cx, cy]` (pixel-centre convention) and
/// `[k1, k2, k3, k4]`.
pub fn dslr_camera(w: usize, h: usize) -> ([f64; 4], [f64; 4]) {
    let fx = 0.56 * w as f64;
    (
        [fx, 0.995 * fx, (w as f64 - 1.0) / 2.0 + 1.3, (h as f64 - 1.0) / 2.0 - 0.7],
        [0.03, -0.012, 0.004, -0.0006],
    )
}

fn theta_d(k: &[f64; 4], t: f64) -> f64 {
    let t2 = t * t;
    t * (1.0 + k[0] * t2 + k[1] * t2 * t2 + k[2] * t2 * t2 * t2 + k[3] * t2 * t2 * t2 * t2)
}

/// Camera-frame direction `(a, b, 1)` of distorted pixel `(u, v)`.
pub fn fisheye_ray(cam: &[f64; 4], k: &[f64; 4], u: f64, v: f64) -> Option<(f64, f64)> {
    let (xd, yd) = ((u - cam[2]) / cam[0], (v - cam[3]) / cam[1]);
    let td = (xd * xd + yd * yd).sqrt();
    if td == 0.0 {
        return Some((0.0, 0.0));
    }
    let mut t = td;
    for _ in 0..30 {
        let h = 1e-7;
        let d = (theta_d(k, t + h) - theta_d(k, t - h)) / (2.0 * h);
        t -= (theta_d(k, t) - td) / d;
    }
    if !(t > 0.0 && t < 1.5 && (theta_d(k, t) - td).abs() < 1e-10) {
        return None;
    }
    Some((xd * t.tan() / td, yd * t.tan() / td))
}

/// Distorted pixel of camera-frame direction `(a, b, 1)`.
pub fn fisheye_pixel(cam: &[f64; 4], k: &[f64; 4], a: f64, b: f64) -> (f64, f64) {
    let r = (a * a + b * b).sqrt();
    let s = if r == 0.0 { 1.0 } else { theta_d(k, r.atan()) / r };
    (cam[0] * s * a + cam[2], cam[1] * s * b + cam[3])
}

/// The undistorted pinhole `[fx, fy, cx, cy]` the adapter delivers (module docs).
pub fn undistorted_k(cam: &[f64; 4], k: &[f64; 4], w: usize, h: usize) -> [f64; 4] {
    // Edge midpoints (integer halves, as OpenCV), undistorted to normalised coordinates.
    let mids = [(w / 2, 0), (w, h / 2), (w / 2, h), (0, h / 2)];
    let p: Vec<(f64, f64)> = mids
        .iter()
        .map(|&(u, v)| fisheye_ray(cam, k, u as f64, v as f64).unwrap_or((0.0, 0.0)))
        .collect();
    let ar = cam[0] / cam[1];
    let (mx, my) =
        (p.iter().map(|q| q.0).sum::<f64>() / 4.0, p.iter().map(|q| q.1 * ar).sum::<f64>() / 4.0);
    let xs: Vec<f64> = p.iter().map(|q| q.0).collect();
    let ys: Vec<f64> = p.iter().map(|q| q.1 * ar).collect();
    let lo = |v: &[f64]| v.iter().copied().fold(f64::MAX, f64::min);
    let hi = |v: &[f64]| v.iter().copied().fold(f64::MIN, f64::max);
    let (wf, hf) = (w as f64, h as f64);
    let f = (wf / 2.0 / (mx - lo(&xs)))
        .max(wf / 2.0 / (hi(&xs) - mx))
        .max(hf / 2.0 * ar / (my - lo(&ys)))
        .max(hf / 2.0 * ar / (hi(&ys) - my));
    [f, f / ar, (wf - 1.0) / 2.0, (hf - 1.0) / 2.0]
}

/// The colour geloc-synth's renderer gives the ray (Lambert + ambient, sky gradient on a miss).
pub fn shade(scene: &Scene, ray: &Ray) -> [u8; 3] {
    let c = match scene.cast(ray) {
        Some(s) => {
            let tex = scene.objects()[s.object].texture.color(s.hit.uv);
            let lambert = s.hit.normal.dot(&scene.light()).max(0.0);
            let mut shade = AMBIENT + DIFFUSE * lambert;
            if s.in_hole {
                shade *= 0.3;
            }
            tex.map(|x| x * shade)
        }
        None => {
            let e = (ray.dir.z / ray.dir.norm()).clamp(0.0, 1.0);
            let (hz, zn) = ([0.82, 0.86, 0.92], [0.32, 0.52, 0.86]);
            [0, 1, 2].map(|i| hz[i] + (zn[i] - hz[i]) * e)
        }
    };
    c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// Whether distorted pixel `(u, v)` is anonymised in the DSLR masks.
pub fn dslr_anonymised(u: usize, v: usize, w: usize, h: usize) -> bool {
    (w / 2..w / 2 + w / 6).contains(&u) && (h / 3..h / 2).contains(&v)
}

/// The world ray of camera-frame direction `(a, b, 1)` of a view.
fn world_ray(pose: &geloc_core::WorldFromCam, a: f64, b: f64) -> Ray {
    Ray {
        origin: Point3::from(pose.translation()),
        dir: pose.apply_vector(&Vector3::new(a, b, 1.0)),
    }
}

/// Ground-truth depth of undistorted pixel `(u, v)` (module docs), 0 when invalid.
fn gt_depth_at(
    scene: &Scene,
    pose: &geloc_core::WorldFromCam,
    (cam, k, kp): (&[f64; 4], &[f64; 4], &[f64; 4]),
    u: usize,
    v: usize,
    (w, h): (usize, usize),
) -> f32 {
    let (a, b) = ((u as f64 - kp[2]) / kp[0], (v as f64 - kp[3]) / kp[1]);
    let (sx, sy) = fisheye_pixel(cam, k, a, b);
    if !(sx >= 0.0 && sy >= 0.0 && sx <= (w - 1) as f64 && sy <= (h - 1) as f64) {
        return 0.0;
    }
    let (x0, y0) = (sx.floor() as usize, sy.floor() as usize);
    let (fx, fy) = (sx - x0 as f64, sy - y0 as f64);
    let mut masked_weight = 0.0;
    for (du, dv, wt) in [
        (0, 0, (1.0 - fx) * (1.0 - fy)),
        (1, 0, fx * (1.0 - fy)),
        (0, 1, (1.0 - fx) * fy),
        (1, 1, fx * fy),
    ] {
        if dslr_anonymised((x0 + du).min(w - 1), (y0 + dv).min(h - 1), w, h) {
            masked_weight += wt;
        }
    }
    if masked_weight * 255.0 > 0.5 {
        return 0.0;
    }
    match scene.cast(&world_ray(pose, a, b)) {
        Some(s) if (0.05..=20.0).contains(&s.hit.t) => s.hit.t as f32,
        _ => 0.0,
    }
}

/// Writes DSLR frame `n` (view `view` of `scene`) and returns its COLMAP image line and its
/// ground truth. `files` counts the files written.
pub fn write_dslr_frame(
    out: &Path,
    sid: &str,
    scene: &Scene,
    view: usize,
    n: usize,
    gt_index: usize,
    (w, h): (usize, usize),
) -> Result<(String, GtFrame), LayoutError> {
    let (cam, k) = dslr_camera(w, h);
    let pose = scene.view(view)?.world_from_cam;
    let ddir = out.join("data").join(sid).join("dslr");
    let stem = format!("DSC{:05}", 100 + n);
    let rgb: Vec<u8> = (0..h)
        .into_par_iter()
        .flat_map_iter(|v| {
            (0..w).flat_map(move |u| match fisheye_ray(&cam, &k, u as f64, v as f64) {
                Some((a, b)) => shade(scene, &world_ray(&pose, a, b)),
                None => [0, 0, 0],
            })
        })
        .collect();
    write(&ddir.join(format!("resized_images/{stem}.JPG")), &jpeg_rgb(w, h, &rgb, 95)?)?;
    let mask: Vec<u8> =
        (0..w * h).map(|p| if dslr_anonymised(p % w, p / w, w, h) { 0 } else { 255 }).collect();
    write(&ddir.join(format!("resized_anon_masks/{stem}.png")), &png_gray8(w, h, &mask)?)?;
    // Ground truth in the undistorted pinhole camera.
    let kp = undistorted_k(&cam, &k, w, h);
    let depth: Vec<f32> = (0..w * h)
        .into_par_iter()
        .map(|p| gt_depth_at(scene, &pose, (&cam, &k, &kp), p % w, p / w, (w, h)))
        .collect();
    let depth_name = write_gt_depth(out, sid, gt_index, &depth)?;
    let (r, t) = cam_from_world_rt(&pose);
    let q = quat_from_rot(&r);
    let line = format!(
        "{} {} {} {} {} {} {} {} 1 {stem}.JPG\n\n",
        n + 1,
        q[0],
        q[1],
        q[2],
        q[3],
        t[0],
        t[1],
        t[2]
    );
    let gt = GtFrame {
        frame_id: stem,
        width: w,
        height: h,
        k: kp,
        world_from_cam: m4(&pose),
        depth_f32: Some(depth_name),
        depth_tolerance: "mesh",
    };
    Ok((line, gt))
}

/// The COLMAP `cameras.txt` of the DSLR (one `OPENCV_FISHEYE` camera, pixel-edge cx, cy).
pub fn dslr_cameras_txt((w, h): (usize, usize)) -> String {
    let (c, k) = dslr_camera(w, h);
    format!(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, \
         PARAMS[]\n1 OPENCV_FISHEYE {w} {h} {} {} {} {} {} {} {} {}\n",
        c[0],
        c[1],
        c[2] + 0.5,
        c[3] + 0.5,
        k[0],
        k[1],
        k[2],
        k[3]
    )
}

/// A triangle mesh in world coordinates.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Vertex colours.
    pub colors: Vec<[u8; 3]>,
    /// Triangles.
    pub faces: Vec<[u32; 3]>,
}

/// Triangulates the scene's objects.
pub fn scene_mesh(scene: &Scene) -> Mesh {
    let (mut vs, mut cs, mut fs) = (Vec::new(), Vec::new(), Vec::new());
    for obj in scene.objects() {
        let col = obj.texture.color([0.0, 0.0]).map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8);
        let base = vs.len() as u32;
        match obj.shape {
            Shape::Quad { origin, u_axis, v_axis, half_u, half_v } => {
                for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let p = origin + u_axis * (su * half_u) + v_axis * (sv * half_v);
                    vs.push([p.x, p.y, p.z]);
                }
                fs.extend([[base, base + 1, base + 2], [base, base + 2, base + 3]]);
            }
            Shape::Cuboid { center, rotation, half } => {
                for i in 0..8 {
                    let s = Vector3::new(
                        if i & 1 == 0 { -half.x } else { half.x },
                        if i & 2 == 0 { -half.y } else { half.y },
                        if i & 4 == 0 { -half.z } else { half.z },
                    );
                    let p = center + rotation * s;
                    vs.push([p.x, p.y, p.z]);
                }
                // Faces as corner-bit quads: x-, x+, y-, y+, z-, z+.
                for q in [
                    [0, 2, 6, 4],
                    [1, 5, 7, 3],
                    [0, 4, 5, 1],
                    [2, 3, 7, 6],
                    [0, 1, 3, 2],
                    [4, 6, 7, 5],
                ] {
                    let q = q.map(|i: u32| base + i);
                    fs.extend([[q[0], q[1], q[2]], [q[0], q[2], q[3]]]);
                }
            }
            Shape::Sphere { center, radius } => {
                let (uv, uf) = icosphere(ICOSPHERE_LEVEL);
                for p in uv {
                    let q = center + p * radius;
                    vs.push([q.x, q.y, q.z]);
                }
                fs.extend(uf.into_iter().map(|f| f.map(|i| base + i)));
            }
        }
        cs.resize(vs.len(), col);
    }
    Mesh { vertices: vs, colors: cs, faces: fs }
}

/// A unit icosphere: `level` midpoint subdivisions of the icosahedron, vertices normalised.
fn icosphere(level: usize) -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<Vector3<f64>> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vector3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid = std::collections::BTreeMap::new();
        let mut nf = Vec::with_capacity(f.len() * 4);
        for tri in &f {
            let mut m = [0u32; 3];
            for e in 0..3 {
                let (a, b) = (tri[e], tri[(e + 1) % 3]);
                let key = (a.min(b), a.max(b));
                m[e] = *mid.entry(key).or_insert_with(|| {
                    v.push(((v[a as usize] + v[b as usize]) / 2.0).normalize());
                    (v.len() - 1) as u32
                });
            }
            nf.extend([[tri[0], m[0], m[2]], [tri[1], m[1], m[0]], [tri[2], m[2], m[1]], m]);
        }
        f = nf;
    }
    (v, f)
}

/// Binary little-endian PLY bytes of a mesh (float x y z, uchar red green blue; faces as
/// `list uchar int vertex_indices`), as ScanNet++'s `mesh_aligned_0.05.ply`.
pub fn ply_bytes(mesh: &Mesh) -> Vec<u8> {
    let (vs, cs, fs) = (&mesh.vertices, &mesh.colors, &mesh.faces);
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\ncomment geloc-layouts synthetic scan\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        vs.len(),
        fs.len()
    )
    .into_bytes();
    for (v, c) in vs.iter().zip(cs) {
        for x in v {
            b.extend_from_slice(&(*x as f32).to_le_bytes());
        }
        b.extend_from_slice(c);
    }
    for f in fs {
        b.push(3);
        for i in f {
            b.extend_from_slice(&(*i as i32).to_le_bytes());
        }
    }
    b
}
