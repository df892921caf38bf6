//! ScanNet++ raw release (scannetpp `common/scene_release.py`, datasets.md §2.1): the iPhone
//! stream (after the toolkit's `iphone/prepare_iphone_data.py` RGB/mask extraction), the DSLR
//! stream and the scan mesh ([`super::scannetpp_dslr`]):
//!
//! ```text
//! <out>/splits/nvs_sem_train.txt                      scene ids, one per line
//! <out>/data/<scene_id>/iphone/rgb/frame_NNNNNN.jpg
//! <out>/data/<scene_id>/iphone/rgb_masks/frame_NNNNNN.png   anonymisation: 255 valid, 0 masked
//! <out>/data/<scene_id>/iphone/depth/frame_NNNNNN.png       uint16 mm (scenes k % 3 == 0), or
//! <out>/data/<scene_id>/iphone/depth.bin                    (scenes k % 3 == 1: whole-file
//!        raw deflate of float32 m; k % 3 == 2: per-frame, LZ4 uint16 mm / deflate float32 m)
//! <out>/data/<scene_id>/iphone/colmap/{cameras,images,points3D}.txt   OPENCV camera
//! <out>/data/<scene_id>/dslr/{resized_images,resized_anon_masks,colmap}/...   fisheye
//! <out>/data/<scene_id>/scans/mesh_aligned_0.05.ply
//! ```
//!
//! Forward conversion written here: COLMAP `images.txt` world-to-camera qvec/tvec, the
//! `OPENCV` camera with the principal point in COLMAP's pixel-edge convention (`cx + 0.5`),
//! with zero distortion in even scenes and [`IPHONE_DISTORTION`] in odd ones
//! ([`super::scannetpp_opencv`]: their RGB and depth are rendered through the distorted
//! lens, and the ground truth is the undistorted pinhole camera and the nearest-neighbour
//! remap of the stored depth and mask that DUSt3R's undistortion gives). Frame `NNNNNN` is `10 i` (the
//! extraction keeps every 10th video frame). Each mask has an anonymised rectangle in the
//! upper-left quarter; the ground-truth depth is 0 there (DUSt3R: `depth[mask < 255] = 0`).
//!
//! Scene `k`'s views alternate: view `2i` is iPhone frame `i`, view `2i + 1` DSLR frame `i`
//! (DSLR images at [`dslr_size`] of the spec width, 3:2).
//! Depth PNG scenes write RGB and depth at the spec size (default 256 x 192). `depth.bin`
//! scenes write RGB at [`bin_rgb_size`] (4:3 at the spec width) and depth at the fixed 256 x 192 of the real sensor,
//! one depth frame per video frame (frames between the kept ones are all 0); depth pixel
//! `(x, y)` holds the exact depth at RGB position `(sx(x), sy(y))` with
//! `sx(x) = (x + 0.5) W / 256 - 0.5` (same camera, K scaled). The ground truth at the RGB
//! resolution is depth pixel `(floor((u + 0.5) 256 / W), floor((v + 0.5) 192 / H))` for RGB
//! pixel `(u, v)` (nearest, pixel-centre aligned, as DUSt3R's `INTER_NEAREST_EXACT` for
//! ARKitScenes), in metres as the file stores them (millimetres for LZ4 frames). No depth
//! holes (the mesh has none). Metric.

use std::path::Path;

use geloc_core::DepthMap;
use geloc_synth::{Frame, Rig, Scene, SceneSpec};
use rayon::prelude::*;

use super::common::{
    cam_from_world_rt, jpeg_rgb, k4, m4, png_gray16, png_gray8, quat_from_rot, scene_seed, size,
    write, write_gt_depth, write_gt_scene, GtFrame, GtScene,
};
use super::scannetpp_depth_bin::{self as dbin, FramePayload};
use super::scannetpp_dslr::{
    dslr_cameras_txt, dslr_size, ply_bytes, scene_mesh, shade, write_dslr_frame,
};
use super::scannetpp_opencv::{
    iphone_distorted, nearest_source, ray_depth, undistort_pixel, undistorted_k, world_ray,
    IPHONE_DISTORTION,
};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The ScanNet++ writer (iPhone, DSLR, mesh).
#[derive(Debug, Clone, Copy, Default)]
pub struct ScannetPp;

/// RGB size of the iPhone frames of `depth.bin` scenes for a spec width `w`: `w x 3w/4`,
/// the sensor's 4:3 (the real RGB is 1920 x 1440 over 256 x 192 depth).
pub fn bin_rgb_size(w: usize) -> (usize, usize) {
    (w, (3 * w / 4).max(1))
}

/// How a scene's iPhone depth is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IphoneDepth {
    /// Extracted `depth/frame_NNNNNN.png`, uint16 mm, at the RGB size.
    Png,
    /// `depth.bin`, one raw-deflate stream of float32 metres.
    BinWhole,
    /// `depth.bin`, per-frame payloads (kept frames alternate LZ4 mm / deflate f32).
    BinPerFrame,
}

/// The iPhone depth storage of scene `k`.
pub fn iphone_depth_mode(k: usize) -> IphoneDepth {
    match k % 3 {
        0 => IphoneDepth::Png,
        1 => IphoneDepth::BinWhole,
        _ => IphoneDepth::BinPerFrame,
    }
}

/// Scene id of scene `k` (ScanNet++ ids are 10 hex digits).
pub fn scene_id(k: usize) -> String {
    format!("{:010x}", 0x0a_5b7c_3d00_u64 + 0x10f1 * k as u64)
}

/// Whether pixel (u, v) of a `w x h` frame is anonymised in the mask.
pub fn anonymised(u: usize, v: usize, w: usize, h: usize) -> bool {
    (w / 8..w / 4).contains(&u) && (h / 8..h / 4).contains(&v)
}

/// The synthetic scene of scene `k` of `spec` (views `2i`: iPhone frame `i`, `2i + 1`: DSLR
/// frame `i`; no depth holes), as the writer renders it.
pub fn scene_for(spec: &LayoutSpec, k: usize) -> Result<Scene, LayoutError> {
    let (width, height) = size(spec, (256, 192))?;
    let (rw, rh) = if iphone_depth_mode(k) == IphoneDepth::Png {
        (width, height)
    } else {
        bin_rgb_size(width)
    };
    let mut sspec = SceneSpec::new(Rig::Indoor, 2 * spec.frames, rw, rh, scene_seed(spec.seed, k));
    sspec.holes = false;
    Ok(Scene::generate(&sspec)?)
}

const COLMAP_CAMS_HEADER: &str =
    "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
const COLMAP_IMS_HEADER: &str = "# Image list with two lines of data per image:\n#   IMAGE_ID, \
    QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n";

impl Layout for ScannetPp {
    fn name(&self) -> &'static str {
        "scannetpp"
    }

    fn description(&self) -> &'static str {
        "ScanNet++: iPhone rgb JPEG + masks + depth (uint16 mm PNG or depth.bin), DSLR fisheye \
         JPEG + anon masks (COLMAP OPENCV_FISHEYE), scan mesh PLY"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (width, _) = size(spec, (256, 192))?;
        let dsize = dslr_size(width);
        let mut summary = WriteSummary::default();
        let mut split = String::new();
        for k in 0..spec.scenes {
            let sid = scene_id(k);
            split.push_str(&sid);
            split.push('\n');
            let mode = iphone_depth_mode(k);
            let scene = scene_for(spec, k)?;
            let mut gt =
                GtScene { dataset: "scannetpp", scene: sid.clone(), metric: true, frames: vec![] };
            // DSLR frames first: "DSC..." sorts before "frame_...".
            let mut dims = String::from(COLMAP_IMS_HEADER);
            for i in 0..spec.frames {
                let (line, g) =
                    write_dslr_frame(out, &sid, &scene, 2 * i + 1, i, gt.frames.len(), dsize)?;
                dims.push_str(&line);
                gt.frames.push(g);
                summary.files += 2;
                summary.frames += 1;
            }
            let scene_dir = out.join("data").join(&sid);
            let ddir = scene_dir.join("dslr").join("colmap");
            write(&ddir.join("cameras.txt"), dslr_cameras_txt(dsize).as_bytes())?;
            write(&ddir.join("images.txt"), dims.as_bytes())?;
            write(&ddir.join("points3D.txt"), b"# 3D point list\n")?;
            let mesh = scene_mesh(&scene);
            write(&scene_dir.join("scans").join("mesh_aligned_0.05.ply"), &ply_bytes(&mesh))?;
            summary.files += 4;
            let lens = iphone_distorted(k).then_some(IPHONE_DISTORTION);
            summary.files += write_iphone(out, &sid, &scene, spec.frames, (mode, lens), &mut gt)?;
            summary.frames += spec.frames;
            write_gt_scene(out, &gt)?;
            summary.files += 1;
            summary.scenes += 1;
        }
        write(&out.join("splits").join("nvs_sem_train.txt"), split.as_bytes())?;
        summary.files += 1;
        Ok(summary)
    }
}

/// Writes the iPhone frames (views `2i`) and returns the number of files written.
fn write_iphone(
    out: &Path,
    sid: &str,
    scene: &Scene,
    frames: usize,
    (mode, lens): (IphoneDepth, Option<[f64; 4]>),
    gt: &mut GtScene,
) -> Result<usize, LayoutError> {
    let idir = out.join("data").join(sid).join("iphone");
    let mut files = 0;
    let mut cams = String::from(COLMAP_CAMS_HEADER);
    let mut ims = String::from(COLMAP_IMS_HEADER);
    let mut bin_frames: Vec<(Vec<f32>, FramePayload)> = Vec::new();
    for i in 0..frames {
        let f = match lens {
            None => scene.render_frame(2 * i)?,
            Some(d) => render_distorted(scene, 2 * i, &d)?,
        };
        let stem = format!("frame_{:06}", 10 * i);
        let (w, h) = (f.width, f.height);
        let kk = &f.intrinsics;
        let cam = [kk.fx, kk.fy, kk.cx, kk.cy];
        write(&idir.join(format!("rgb/{stem}.jpg")), &jpeg_rgb(w, h, &f.rgb, 90)?)?;
        let mask: Vec<u8> =
            (0..w * h).map(|p| if anonymised(p % w, p / w, w, h) { 0 } else { 255 }).collect();
        write(&idir.join(format!("rgb_masks/{stem}.png")), &png_gray8(w, h, &mask)?)?;
        files += 2;
        let (gt_full, tolerance) = if mode == IphoneDepth::Png {
            let mm: Vec<u16> = f.depth.data().iter().map(|&z| dbin::to_mm(z)).collect();
            write(&idir.join(format!("depth/{stem}.png")), &png_gray16(w, h, &mm)?)?;
            files += 1;
            let d: Vec<f32> =
                f.depth.data().iter().map(|&z| if dbin::to_mm(z) > 0 { z } else { 0.0 }).collect();
            (d, "mm")
        } else {
            // Depth at the sensor's 256 x 192, sampled at the matching RGB sub-pixels.
            let (dw, dh) = (dbin::WIDTH, dbin::HEIGHT);
            let mut d = Vec::with_capacity(dw * dh);
            for y in 0..dh {
                for x in 0..dw {
                    let u = (x as f64 + 0.5) * w as f64 / dw as f64 - 0.5;
                    let v = (y as f64 + 0.5) * h as f64 / dh as f64 - 0.5;
                    let z = match lens {
                        None => scene.depth_at(2 * i, u, v)?.unwrap_or(0.0),
                        Some(d) => undistort_pixel(&cam, &d, u, v).map_or(0.0, |(x, y)| {
                            f64::from(ray_depth(scene, &f.world_from_cam, x, y))
                        }),
                    };
                    d.push(if z > 0.0 && z * 1000.0 <= 65535.0 { z as f32 } else { 0.0 });
                }
            }
            let payload = if mode == IphoneDepth::BinPerFrame && i % 2 == 0 {
                FramePayload::Lz4Mm
            } else {
                FramePayload::DeflateF32
            };
            // What the adapter reads back: millimetres for LZ4 frames, f32 as stored otherwise.
            let stored: Vec<f32> = match payload {
                FramePayload::Lz4Mm => {
                    d.iter().map(|&z| (f64::from(dbin::to_mm(z)) * 1e-3) as f32).collect()
                }
                FramePayload::DeflateF32 => d.clone(),
            };
            let full: Vec<f32> = (0..w * h)
                .map(|p| {
                    let x = ((p % w) as f64 + 0.5) * dw as f64 / w as f64;
                    let y = ((p / w) as f64 + 0.5) * dh as f64 / h as f64;
                    stored[(y.floor() as usize).min(dh - 1) * dw + (x.floor() as usize).min(dw - 1)]
                })
                .collect();
            if i > 0 {
                for _ in 0..9 {
                    bin_frames.push((vec![0.0; dw * dh], FramePayload::Lz4Mm));
                }
            }
            bin_frames.push((d, payload));
            (full, if payload == FramePayload::Lz4Mm { "mm" } else { "f32" })
        };
        let gt_depth: Vec<f32> =
            gt_full.iter().zip(&mask).map(|(&z, &m)| if m == 255 { z } else { 0.0 }).collect();
        // Distorted lens: the adapter delivers the undistorted camera and the nearest remap.
        let (gt_k, gt_depth) = match lens {
            None => (k4(kk), gt_depth),
            Some(d) => {
                let kp = undistorted_k(&cam, &d, w, h);
                let z = (0..w * h)
                    .map(|p| {
                        nearest_source(&cam, &d, &kp, (p % w, p / w), (w, h))
                            .map_or(0.0, |j| gt_depth[j])
                    })
                    .collect();
                (kp, z)
            }
        };
        let depth_name = write_gt_depth(out, sid, gt.frames.len(), &gt_depth)?;
        let id = i + 1;
        let dist = lens.unwrap_or([0.0; 4]);
        let dist_txt = if lens.is_some() {
            format!("{} {} {} {}", dist[0], dist[1], dist[2], dist[3])
        } else {
            "0 0 0 0".to_owned()
        };
        cams.push_str(&format!(
            "{id} OPENCV {w} {h} {} {} {} {} {dist_txt}\n",
            kk.fx,
            kk.fy,
            kk.cx + 0.5,
            kk.cy + 0.5
        ));
        let (r, t) = cam_from_world_rt(&f.world_from_cam);
        let q = quat_from_rot(&r);
        ims.push_str(&format!(
            "{id} {} {} {} {} {} {} {} {id} {stem}.jpg\n\n",
            q[0], q[1], q[2], q[3], t[0], t[1], t[2]
        ));
        gt.frames.push(GtFrame {
            frame_id: stem,
            width: w,
            height: h,
            k: gt_k,
            world_from_cam: m4(&f.world_from_cam),
            depth_f32: Some(depth_name),
            depth_tolerance: tolerance,
        });
    }
    match mode {
        IphoneDepth::Png => {}
        IphoneDepth::BinWhole => {
            let raw: Vec<Vec<f32>> = bin_frames.into_iter().map(|(d, _)| d).collect();
            write(&idir.join("depth.bin"), &dbin::whole_file(&raw)?)?;
            files += 1;
        }
        IphoneDepth::BinPerFrame => {
            write(&idir.join("depth.bin"), &dbin::per_frame(&bin_frames)?)?;
            files += 1;
        }
    }
    let cdir = idir.join("colmap");
    write(&cdir.join("cameras.txt"), cams.as_bytes())?;
    write(&cdir.join("images.txt"), ims.as_bytes())?;
    write(&cdir.join("points3D.txt"), b"# 3D point list\n")?;
    Ok(files + 3)
}

/// Frame `view` of `scene` seen through the distorted lens `d` (same K, pose and size as the
/// pinhole frame): each pixel centre is undistorted and its exact ray shaded and cast (depth
/// 0 where the inverse does not converge or nothing is hit).
fn render_distorted(scene: &Scene, view: usize, d: &[f64; 4]) -> Result<Frame, LayoutError> {
    let v = scene.view(view)?;
    let (w, h) = (scene.spec().width, scene.spec().height);
    let k = v.intrinsics;
    let cam = [k.fx, k.fy, k.cx, k.cy];
    let pose = v.world_from_cam;
    let px: Vec<([u8; 3], f32)> = (0..w * h)
        .into_par_iter()
        .map(|p| match undistort_pixel(&cam, d, (p % w) as f64, (p / w) as f64) {
            Some((x, y)) => (shade(scene, &world_ray(&pose, x, y)), ray_depth(scene, &pose, x, y)),
            None => ([0, 0, 0], 0.0),
        })
        .collect();
    let rgb = px.iter().flat_map(|p| p.0).collect();
    let depth = DepthMap::from_f32(w, h, px.iter().map(|p| p.1).collect())
        .map_err(|e| LayoutError::Encode { what: "depth", detail: e.to_string() })?
        .0;
    Ok(Frame {
        index: view,
        width: w,
        height: h,
        rgb,
        depth,
        intrinsics: k,
        world_from_cam: pose,
        camera: v.camera,
        group: v.group,
    })
}
