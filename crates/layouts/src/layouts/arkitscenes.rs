//! ARKitScenes raw layout (apple/ARKitScenes `DATA.md`, `raw/README.md`; datasets.md §3.1):
//!
//! ```text
//! <out>/raw/metadata.csv                                   video_id,visit_id,fold,sky_direction
//! <out>/raw/{Training,Validation}/<video_id>/
//!   lowres_wide/<video_id>_<ts>.png                        RGB (sensor orientation)
//!   lowres_depth/<video_id>_<ts>.png                       uint16 millimetres, 0 = invalid
//!   lowres_wide_intrinsics/<video_id>_<ts>.pincam          "w h fx fy cx cy"
//!   lowres_wide.traj                                       "ts rx ry rz tx ty tz" (world-to-camera)
//! ```
//!
//! `<ts>` has three decimals; frame `i` is at `100.000 + 0.050 i` s. The intrinsics file of
//! every third frame is named with a timestamp 0.001 s later (Apple's loader tolerates
//! +-0.001). The trajectory has no sample at the frame times: two samples at `t -+ 0.004 s`
//! whose camera centres differ by `-+d` and rotations by `exp(-+w)` (right-multiplied on the
//! camera-to-world rotation), so the frame pose is exactly their midpoint (slerp + lerp).
//!
//! Sky direction: scene `k` uses `["Up", "Left", "Right", "Down"][k % 4]`. The rendered
//! (upright) frame is what a reader must deliver after rotating per the sky direction as
//! Apple does (`Left` -> 90 deg clockwise, `Right` -> 90 deg counter-clockwise, `Down` ->
//! 180 deg), so the writer stores the *inverse* rotation of the render with the sensor
//! camera's exact K and pose (derived here: storing the render rotated 90 deg CCW maps pixel
//! (u, v) to (v, W-1-u), K to (fy, fx, cy, W-1-cx) and camera axes to (y, -x, z)).
//! Frames are rendered [`CROP_LEFT`] columns and [`CROP_TOP`] rows larger than the requested
//! size and then cropped by that much, so the stored images have the real `lowres_wide` size
//! (256x192 by default; a 512-wide bucket gets whole images) while the principal point is
//! off-centre as on a real device (which is what makes DUSt3R's rotated principal point
//! wrong). Metric; the ground truth is the upright cropped render.

use std::path::Path;

use geloc_core::WorldFromCam;
use geloc_synth::{Rig, Scene, SceneSpec};
use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3};

use super::common::{
    k4, m4, png_gray16, png_rgb, quat_from_rot, scene_seed, write, write_gt_depth, write_gt_scene,
    GtFrame, GtScene,
};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The ARKitScenes writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct ArkitScenes;

/// Columns cropped from the left of every render (moves the principal point off-centre).
pub const CROP_LEFT: usize = 3;
/// Rows cropped from the top of every render.
pub const CROP_TOP: usize = 2;

/// Sky direction of scene `k`.
pub fn sky_direction(k: usize) -> &'static str {
    ["Up", "Left", "Right", "Down"][k % 4]
}

/// Video id of scene `k`.
pub fn video_id(k: usize) -> u64 {
    41_069_021 + 1_000 * k as u64
}

/// Split folder of scene `k` (odd scenes in `Validation`).
pub fn fold(k: usize) -> &'static str {
    if k % 2 == 0 {
        "Training"
    } else {
        "Validation"
    }
}

/// Timestamp of frame `i`, seconds.
pub fn timestamp(i: usize) -> f64 {
    100.0 + 0.05 * i as f64
}

/// How the stored (sensor) raster relates to the upright render.
#[derive(Clone, Copy)]
enum Store {
    Same,
    /// Stored = render rotated 90 deg counter-clockwise.
    Ccw,
    /// Stored = render rotated 90 deg clockwise.
    Cw,
    Half,
}

impl Store {
    fn of_sky(sky: &str) -> Self {
        match sky {
            "Left" => Store::Ccw, // reader rotates clockwise
            "Right" => Store::Cw, // reader rotates counter-clockwise
            "Down" => Store::Half,
            _ => Store::Same,
        }
    }

    /// Stored pixel of render pixel (u, v) in a `w x h` render; and the stored size.
    fn map(self, u: usize, v: usize, w: usize, h: usize) -> (usize, usize) {
        match self {
            Store::Same => (u, v),
            Store::Ccw => (v, w - 1 - u),
            Store::Cw => (h - 1 - v, u),
            Store::Half => (w - 1 - u, h - 1 - v),
        }
    }

    fn size(self, w: usize, h: usize) -> (usize, usize) {
        match self {
            Store::Same | Store::Half => (w, h),
            Store::Ccw | Store::Cw => (h, w),
        }
    }

    fn raster<T: Copy + Default, const C: usize>(self, data: &[T], w: usize, h: usize) -> Vec<T> {
        let (nw, nh) = self.size(w, h);
        let mut out = vec![T::default(); nw * nh * C];
        for v in 0..h {
            for u in 0..w {
                let (x, y) = self.map(u, v, w, h);
                for c in 0..C {
                    out[(y * nw + x) * C + c] = data[(v * w + u) * C + c];
                }
            }
        }
        out
    }

    /// Stored K `[fx, fy, cx, cy]` of render K.
    fn k(self, k: [f64; 4], w: usize, h: usize) -> [f64; 4] {
        let [fx, fy, cx, cy] = k;
        let (w1, h1) = (w as f64 - 1.0, h as f64 - 1.0);
        match self {
            Store::Same => k,
            Store::Ccw => [fy, fx, cy, w1 - cx],
            Store::Cw => [fy, fx, h1 - cy, cx],
            Store::Half => [fx, fy, w1 - cx, h1 - cy],
        }
    }

    /// `M` with `X_stored_cam = M X_render_cam`.
    fn axes(self) -> Matrix3<f64> {
        match self {
            Store::Same => Matrix3::identity(),
            Store::Ccw => Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            Store::Cw => Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            Store::Half => Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0),
        }
    }
}

/// Camera-to-world rotation and centre of the stored camera.
fn stored_pose(pose: &WorldFromCam, store: Store) -> (Matrix3<f64>, Vector3<f64>) {
    let m: Matrix4<f64> = pose.matrix4();
    let r = m.fixed_view::<3, 3>(0, 0).into_owned() * store.axes().transpose();
    (r, m.fixed_view::<3, 1>(0, 3).into_owned())
}

/// A `.traj` line of a camera-to-world rotation `r` and centre `c` (world-to-camera
/// axis-angle and translation, full precision).
fn traj_line(ts: f64, r: &Matrix3<f64>, c: &Vector3<f64>) -> String {
    let rw = r.transpose();
    let t = -(rw * c);
    let mut rows = [[0.0; 3]; 3];
    for (i, row) in rows.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = rw[(i, j)];
        }
    }
    let q = quat_from_rot(&rows);
    let n = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let angle = 2.0 * n.atan2(q[0]);
    let aa =
        if n > 0.0 { [q[1] / n * angle, q[2] / n * angle, q[3] / n * angle] } else { [0.0; 3] };
    format!("{ts} {} {} {} {} {} {}\n", aa[0], aa[1], aa[2], t[0], t[1], t[2])
}

impl Layout for ArkitScenes {
    fn name(&self) -> &'static str {
        "arkitscenes"
    }

    fn description(&self) -> &'static str {
        "ARKitScenes raw: lowres_wide PNG, lowres_depth uint16 mm, .pincam, lowres_wide.traj, metadata.csv sky direction"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        // The real lowres_wide size; the render is cropped down to it (see the module docs).
        let (width, height) = (spec.width.unwrap_or(256), spec.height.unwrap_or(192));
        let raw = out.join("raw");
        let mut summary = WriteSummary::default();
        let mut csv = String::from("video_id,visit_id,fold,sky_direction\n");
        for k in 0..spec.scenes {
            let vid = video_id(k);
            let sky = sky_direction(k);
            let store = Store::of_sky(sky);
            csv.push_str(&format!("{vid},{},{},{sky}\n", 420_000 + k, fold(k)));
            let vdir = raw.join(fold(k)).join(vid.to_string());
            let scene = Scene::generate(&SceneSpec::new(
                Rig::Indoor,
                spec.frames,
                width + CROP_LEFT,
                height + CROP_TOP,
                scene_seed(spec.seed, k),
            ))?;
            let frames = scene.render_all()?;
            let scene_id = format!("{}/{vid}", fold(k));
            let mut gt = GtScene {
                dataset: "arkitscenes",
                scene: scene_id.clone(),
                metric: true,
                frames: vec![],
            };
            let mut traj = String::new();
            for (i, f) in frames.iter().enumerate() {
                let ts = timestamp(i);
                let tss = format!("{ts:.3}");
                // Crop the render so the principal point is off-centre like a real device's.
                let (w, h) = (f.width - CROP_LEFT, f.height - CROP_TOP);
                let crop = |c: usize| -> Vec<usize> {
                    (CROP_TOP..f.height)
                        .flat_map(|v| (CROP_LEFT..f.width).map(move |u| v * f.width + u))
                        .flat_map(|p| (0..c).map(move |k| p * c + k))
                        .collect()
                };
                let rgb_c: Vec<u8> = crop(3).into_iter().map(|i| f.rgb[i]).collect();
                let depth_c: Vec<f32> = crop(1).into_iter().map(|i| f.depth.data()[i]).collect();
                let kc = k4(&f.intrinsics);
                let kc = [kc[0], kc[1], kc[2] - CROP_LEFT as f64, kc[3] - CROP_TOP as f64];
                let (sw, sh) = store.size(w, h);
                let rgb = store.raster::<u8, 3>(&rgb_c, w, h);
                write(
                    &vdir.join("lowres_wide").join(format!("{vid}_{tss}.png")),
                    &png_rgb(sw, sh, &rgb)?,
                )?;
                let mm: Vec<u16> = depth_c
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
                let mm = store.raster::<u16, 1>(&mm, w, h);
                write(
                    &vdir.join("lowres_depth").join(format!("{vid}_{tss}.png")),
                    &png_gray16(sw, sh, &mm)?,
                )?;
                let sk = store.k(kc, w, h);
                let pin_ts = if i % 3 == 2 { format!("{:.3}", ts + 0.001) } else { tss.clone() };
                write(
                    &vdir.join("lowres_wide_intrinsics").join(format!("{vid}_{pin_ts}.pincam")),
                    format!("{sw} {sh} {} {} {} {}\n", sk[0], sk[1], sk[2], sk[3]).as_bytes(),
                )?;
                let (r, c) = stored_pose(&f.world_from_cam, store);
                let wv = Vector3::new(0.01, -0.02, 0.015) * (1.0 + i as f64 * 0.1);
                let d = Vector3::new(0.003, 0.001, -0.002);
                let ra = r * Rotation3::from_scaled_axis(-wv).into_inner();
                let rb = r * Rotation3::from_scaled_axis(wv).into_inner();
                traj.push_str(&traj_line(ts - 0.004, &ra, &(c - d)));
                traj.push_str(&traj_line(ts + 0.004, &rb, &(c + d)));
                let depth_gt: Vec<f32> =
                    depth_c.iter().map(|&z| if z * 1000.0 <= 65535.0 { z } else { 0.0 }).collect();
                let depth_name = write_gt_depth(out, &scene_id, i, &depth_gt)?;
                gt.frames.push(GtFrame {
                    frame_id: tss,
                    width: w,
                    height: h,
                    k: kc,
                    world_from_cam: m4(&f.world_from_cam),
                    depth_f32: Some(depth_name),
                    depth_tolerance: "mm",
                });
                summary.files += 3;
                summary.frames += 1;
            }
            write(&vdir.join("lowres_wide.traj"), traj.as_bytes())?;
            write_gt_scene(out, &gt)?;
            summary.files += 1;
            summary.scenes += 1;
        }
        write(&raw.join("metadata.csv"), csv.as_bytes())?;
        summary.files += 1;
        Ok(summary)
    }
}
