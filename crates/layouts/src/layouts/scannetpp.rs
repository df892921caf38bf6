//! ScanNet++ iPhone layout after the toolkit's `iphone/prepare_iphone_data.py` extraction
//! (scannetpp `common/scene_release.py`, datasets.md §2.1):
//!
//! ```text
//! <out>/splits/nvs_sem_train.txt                      scene ids, one per line
//! <out>/data/<scene_id>/iphone/rgb/frame_NNNNNN.jpg
//! <out>/data/<scene_id>/iphone/rgb_masks/frame_NNNNNN.png   anonymisation: 255 valid, 0 masked
//! <out>/data/<scene_id>/iphone/depth/frame_NNNNNN.png       uint16 millimetres, 0 = invalid
//! <out>/data/<scene_id>/iphone/colmap/{cameras,images,points3D}.txt   OPENCV camera
//! ```
//!
//! Forward conversion written here: COLMAP `images.txt` world-to-camera qvec/tvec, the
//! `OPENCV` camera with the principal point in COLMAP's pixel-edge convention (`cx + 0.5`)
//! and zero distortion (the synthetic camera is a pinhole; the RGB here is written at the
//! depth resolution, which the real 1920x1440 RGB is not). Frame `NNNNNN` is `10 i` (the
//! extraction keeps every 10th video frame). Each mask has an anonymised rectangle in the
//! upper-left quarter; the ground-truth depth is 0 there (DUSt3R: `depth[mask < 255] = 0`).
//! DSLR data (fisheye, mesh-rendered depth) is not written. Metric.

use std::path::Path;

use geloc_synth::{Rig, Scene, SceneSpec};

use super::common::{
    cam_from_world_rt, jpeg_rgb, k4, m4, png_gray16, png_gray8, quat_from_rot, scene_seed, write,
    write_gt_depth, write_gt_scene, GtFrame, GtScene,
};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The ScanNet++ (iPhone) writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct ScannetPp;

/// Scene id of scene `k` (ScanNet++ ids are 10 hex digits).
pub fn scene_id(k: usize) -> String {
    format!("{:010x}", 0x0a_5b7c_3d00_u64 + 0x10f1 * k as u64)
}

/// Whether pixel (u, v) of a `w x h` frame is anonymised in the mask.
pub fn anonymised(u: usize, v: usize, w: usize, h: usize) -> bool {
    (w / 8..w / 4).contains(&u) && (h / 8..h / 4).contains(&v)
}

impl Layout for ScannetPp {
    fn name(&self) -> &'static str {
        "scannetpp"
    }

    fn description(&self) -> &'static str {
        "ScanNet++ iPhone (extracted): rgb JPEG, anonymisation masks, uint16 mm depth PNG, COLMAP text OPENCV model"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (width, height) = (spec.width.unwrap_or(256), spec.height.unwrap_or(192));
        let mut summary = WriteSummary::default();
        let mut split = String::new();
        for k in 0..spec.scenes {
            let sid = scene_id(k);
            split.push_str(&sid);
            split.push('\n');
            let idir = out.join("data").join(&sid).join("iphone");
            let scene = Scene::generate(&SceneSpec::new(
                Rig::Indoor,
                spec.frames,
                width,
                height,
                scene_seed(spec.seed, k),
            ))?;
            let frames = scene.render_all()?;
            let mut gt =
                GtScene { dataset: "scannetpp", scene: sid.clone(), metric: true, frames: vec![] };
            let mut cams = String::from("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
            let mut ims = String::from("# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
            for (i, f) in frames.iter().enumerate() {
                let stem = format!("frame_{:06}", 10 * i);
                let (w, h) = (f.width, f.height);
                write(&idir.join(format!("rgb/{stem}.jpg")), &jpeg_rgb(w, h, &f.rgb, 90)?)?;
                let mask: Vec<u8> = (0..w * h)
                    .map(|p| if anonymised(p % w, p / w, w, h) { 0 } else { 255 })
                    .collect();
                write(&idir.join(format!("rgb_masks/{stem}.png")), &png_gray8(w, h, &mask)?)?;
                let mm: Vec<u16> = f
                    .depth
                    .data()
                    .iter()
                    .map(|&z| {
                        let v = (f64::from(z) * 1000.0).round();
                        if z > 0.0 && v <= 65535.0 {
                            v as u16
                        } else {
                            0
                        }
                    })
                    .collect();
                write(&idir.join(format!("depth/{stem}.png")), &png_gray16(w, h, &mm)?)?;
                let gt_depth: Vec<f32> = f
                    .depth
                    .data()
                    .iter()
                    .zip(&mask)
                    .map(|(&z, &m)| if m == 255 && z * 1000.0 <= 65535.0 { z } else { 0.0 })
                    .collect();
                let depth_name = write_gt_depth(out, &sid, i, &gt_depth)?;
                let kk = &f.intrinsics;
                let id = i + 1;
                cams.push_str(&format!(
                    "{id} OPENCV {w} {h} {} {} {} {} 0 0 0 0\n",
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
                    k: k4(kk),
                    world_from_cam: m4(&f.world_from_cam),
                    depth_f32: Some(depth_name),
                    depth_tolerance: "mm",
                });
                summary.files += 3;
                summary.frames += 1;
            }
            let cdir = idir.join("colmap");
            write(&cdir.join("cameras.txt"), cams.as_bytes())?;
            write(&cdir.join("images.txt"), ims.as_bytes())?;
            write(&cdir.join("points3D.txt"), b"# 3D point list\n")?;
            write_gt_scene(out, &gt)?;
            summary.files += 3;
            summary.scenes += 1;
        }
        write(&out.join("splits").join("nvs_sem_train.txt"), split.as_bytes())?;
        summary.files += 1;
        Ok(summary)
    }
}
