//! MegaDepth layout: the MegaDepth_v1 MVS release merged per scene with the undistorted COLMAP
//! model D2-Net's `undistort_reconstructions.py` produces (datasets.md §4.1):
//!
//! ```text
//! <out>/<scene>/dense0/imgs/<name>.jpg
//! <out>/<scene>/dense0/depths/<stem>.h5          dataset "depth": f32 HxW, chunked 64x64, gzip
//! <out>/<scene>/dense0/sparse/{cameras,images,points3D}.{txt|bin}   undistorted PINHOLE model
//! ```
//!
//! Scene `k` is named from `["0001", "0015", "0022", ...]` (0015 and 0022 are DUSt3R's
//! validation scenes). Its model is COLMAP text for even `k` and binary for odd `k`.
//! Forward conversion written here: world-to-camera `R = R_wc^T`, `t = -R^T C`, qvec from `R`
//! (Shepperd's method, `qw >= 0`), principal point in COLMAP's pixel-edge convention
//! (`cx + 0.5`). MegaDepth is not metric: every scene is in SfM units, a per-scene scale
//! `s` (0.37 + 0.21 k) times the synthetic metres, applied to translations and depths (the
//! ground truth is in the same SfM units). The last frame of every scene gets a
//! foreground-mask `.h5` instead of a depth map (values 0/1, what D2-Net's size heuristic
//! filters out), so its ground truth has no depth.

use std::path::Path;

use geloc_synth::{Rig, Scene, SceneSpec};

use super::common::{
    cam_from_world_rt, jpeg_rgb, k4, quat_from_rot, scene_seed, write, write_gt_depth,
    write_gt_scene, GtFrame, GtScene,
};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The MegaDepth writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct MegaDepth;

/// Scene name of scene `k`.
pub fn scene_name(k: usize) -> String {
    const NAMES: [&str; 4] = ["0001", "0015", "0022", "0100"];
    NAMES.get(k).map_or_else(|| format!("{:04}", 200 + k), |s| (*s).to_owned())
}

/// SfM scale of scene `k` (SfM units per synthetic metre).
pub fn sfm_scale(k: usize) -> f64 {
    0.37 + 0.21 * k as f64
}

/// Image file name of frame `i` (Flickr-style, as in MegaDepth).
pub fn image_name(i: usize) -> String {
    format!("{:010}_{:010x}_o.jpg", 1_000_000 + 37 * i, 0x5eed_0000_u64 + 977 * i as u64)
}

/// One image of the COLMAP model: (id, qvec, tvec, camera id, name).
struct ModelImage {
    q: [f64; 4],
    t: [f64; 3],
    name: String,
    /// PINHOLE params in COLMAP convention.
    cam: [f64; 4],
    width: usize,
    height: usize,
}

fn write_text_model(dir: &Path, imgs: &[ModelImage]) -> Result<(), LayoutError> {
    let mut cams = String::from(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n",
    );
    cams.push_str(&format!("# Number of cameras: {}\n", imgs.len()));
    let mut ims = String::from(
        "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    ims.push_str(&format!("# Number of images: {}, mean observations per image: 0\n", imgs.len()));
    for (i, m) in imgs.iter().enumerate() {
        let id = i + 1;
        let c = m.cam;
        cams.push_str(&format!(
            "{id} PINHOLE {} {} {} {} {} {}\n",
            m.width, m.height, c[0], c[1], c[2], c[3]
        ));
        ims.push_str(&format!(
            "{id} {} {} {} {} {} {} {} {id} {}\n\n",
            m.q[0], m.q[1], m.q[2], m.q[3], m.t[0], m.t[1], m.t[2], m.name
        ));
    }
    write(&dir.join("cameras.txt"), cams.as_bytes())?;
    write(&dir.join("images.txt"), ims.as_bytes())?;
    write(
        &dir.join("points3D.txt"),
        b"# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n# Number of points: 0, mean track length: 0\n",
    )
}

fn write_bin_model(dir: &Path, imgs: &[ModelImage]) -> Result<(), LayoutError> {
    // COLMAP's write_cameras_binary / write_images_binary / write_points3D_binary layouts.
    let mut cams = (imgs.len() as u64).to_le_bytes().to_vec();
    let mut ims = (imgs.len() as u64).to_le_bytes().to_vec();
    for (i, m) in imgs.iter().enumerate() {
        let id = (i + 1) as i32;
        cams.extend(id.to_le_bytes());
        cams.extend(1i32.to_le_bytes()); // PINHOLE
        cams.extend((m.width as u64).to_le_bytes());
        cams.extend((m.height as u64).to_le_bytes());
        for p in m.cam {
            cams.extend(p.to_le_bytes());
        }
        ims.extend(id.to_le_bytes());
        for v in m.q.iter().chain(&m.t) {
            ims.extend(v.to_le_bytes());
        }
        ims.extend(id.to_le_bytes());
        ims.extend(m.name.as_bytes());
        ims.push(0);
        ims.extend(0u64.to_le_bytes()); // no 2D points
    }
    write(&dir.join("cameras.bin"), &cams)?;
    write(&dir.join("images.bin"), &ims)?;
    write(&dir.join("points3D.bin"), &0u64.to_le_bytes())
}

/// An HDF5 file with a 2D f32 dataset `depth`, chunked 64x64 and gzip-compressed like the
/// real MegaDepth files.
pub fn h5_depth(width: usize, height: usize, data: &[f32]) -> Result<Vec<u8>, LayoutError> {
    let mut b = hdf5_pure::FileBuilder::new();
    b.create_dataset("depth")
        .with_f32_data(data)
        .with_shape(&[height as u64, width as u64])
        .with_chunks(&[64.min(height) as u64, 64.min(width) as u64])
        .with_deflate(4);
    b.finish().map_err(|e| LayoutError::Encode { what: "HDF5", detail: e.to_string() })
}

impl Layout for MegaDepth {
    fn name(&self) -> &'static str {
        "megadepth"
    }

    fn description(&self) -> &'static str {
        "MegaDepth: dense0/imgs + dense0/depths/*.h5 + undistorted COLMAP model (text or binary); SfM units"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (width, height) = (spec.width.unwrap_or(320), spec.height.unwrap_or(240));
        let mut summary = WriteSummary::default();
        for k in 0..spec.scenes {
            let name = scene_name(k);
            let s = sfm_scale(k);
            let dense = out.join(&name).join("dense0");
            let scene = Scene::generate(&SceneSpec::new(
                Rig::Scattered,
                spec.frames,
                width,
                height,
                scene_seed(spec.seed, k),
            ))?;
            let frames = scene.render_all()?;
            let scene_id = format!("{name}/dense0");
            let mut gt = GtScene {
                dataset: "megadepth",
                scene: scene_id.clone(),
                metric: false,
                frames: vec![],
            };
            let mut model = Vec::new();
            let mut order: Vec<(String, usize)> =
                (0..frames.len()).map(|i| (image_name(i), i)).collect();
            order.sort();
            let mut gt_frames = Vec::new();
            for (i, f) in frames.iter().enumerate() {
                let img = image_name(i);
                let stem = img.trim_end_matches(".jpg").to_owned();
                write(&dense.join("imgs").join(&img), &jpeg_rgb(f.width, f.height, &f.rgb, 90)?)?;
                let mask_only = i + 1 == frames.len() && frames.len() > 1;
                let sfm_depth: Vec<f32> = if mask_only {
                    f.depth.data().iter().map(|&z| if z > 0.0 { 1.0 } else { 0.0 }).collect()
                } else {
                    f.depth.data().iter().map(|&z| (f64::from(z) * s) as f32).collect()
                };
                write(
                    &dense.join("depths").join(format!("{stem}.h5")),
                    &h5_depth(f.width, f.height, &sfm_depth)?,
                )?;
                let (r, t) = cam_from_world_rt(&f.world_from_cam);
                let ts = [t[0] * s, t[1] * s, t[2] * s];
                let kk = &f.intrinsics;
                model.push(ModelImage {
                    q: quat_from_rot(&r),
                    t: ts,
                    name: img.clone(),
                    cam: [kk.fx, kk.fy, kk.cx + 0.5, kk.cy + 0.5],
                    width: f.width,
                    height: f.height,
                });
                let depth_name = if mask_only {
                    None
                } else {
                    Some(write_gt_depth(out, &scene_id, i, &sfm_depth)?)
                };
                // Ground-truth pose in SfM units: camera centre scaled by s.
                let mut m = super::common::m4(&f.world_from_cam);
                for row in m.iter_mut().take(3) {
                    row[3] *= s;
                }
                gt_frames.push(GtFrame {
                    frame_id: stem,
                    width: f.width,
                    height: f.height,
                    k: k4(kk),
                    world_from_cam: m,
                    depth_f32: depth_name,
                    depth_tolerance: "f32",
                });
                summary.files += 2;
                summary.frames += 1;
            }
            // Ground truth in the adapter's frame order (sorted image names).
            gt.frames = order.iter().map(|(_, i)| gt_frames[*i].clone()).collect();
            let sparse = dense.join("sparse");
            if k % 2 == 0 {
                write_text_model(&sparse, &model)?;
            } else {
                write_bin_model(&sparse, &model)?;
            }
            summary.files += 3;
            write_gt_scene(out, &gt)?;
            summary.scenes += 1;
        }
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_of_known_rotations() {
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(quat_from_rot(&id), [1.0, 0.0, 0.0, 0.0]);
        // 180 degrees about x: (0, 1, 0, 0).
        let rx = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        assert_eq!(quat_from_rot(&rx), [0.0, 1.0, 0.0, 0.0]);
        // 90 degrees about z: (cos 45, 0, 0, sin 45).
        let rz = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let q = quat_from_rot(&rz);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - h).abs() < 1e-15 && (q[3] - h).abs() < 1e-15 && q[1] == 0.0);
    }
}
