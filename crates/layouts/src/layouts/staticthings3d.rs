//! StaticThings3D as robustmvd's download script leaves it (all five archives extracted into
//! one root; datasets.md §1.1):
//!
//! ```text
//! <out>/frames_cleanpass/TRAIN/{A,B,C}/{seq:04}/{left,right}/{n:04}.png   RGB
//! <out>/frames_finalpass/TRAIN/{A,B,C}/{seq:04}/{left,right}/{n:04}.png   RGB, "final" rendering
//! <out>/depths/TRAIN/{A,B,C}/{seq:04}/{left,right}/{n:04}.float3          f32 z-depth [H, W]
//! <out>/poses/TRAIN/{A,B,C}/{seq:04}/{left,right}/{n:04}.float3           f32 world-to-camera 4x4
//! <out>/intrinsics/TRAIN/{A,B,C}/{seq:04}/{n:04}.float3                   f32 K 3x3, both cameras
//! ```
//!
//! `.float3` (LMB `writeFloat`): `float\n`, `ndim\n`, the dims **reversed** one per line (W
//! before H), raw little-endian f32 in C order. Scene `k` is `TRAIN/{A,B,C}[k % 3]/{k / 3:04}`;
//! frames are numbered from 6 (DUSt3R reads 6..15), one stereo pair per number. Units: the
//! synthetic metres times `1.5 + 0.5 k` (StaticThings3D is not metric). Pixels that see no
//! object are far background at [`BACKGROUND_DEPTH`] units (beyond DUSt3R's 200-unit
//! background threshold); the ground truth marks them invalid. The final pass is the clean
//! image with a horizontal [1 2 1]/4 blur. Because `.float3` stores f32, the ground truth
//! holds the f32-rounded K and the exact inverse of the f32-rounded world-to-camera matrix.

use std::path::Path;

use geloc_synth::{Frame, Rig};

use super::common::{self, GroundTruth};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The StaticThings3D writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct StaticThings3D;

/// Depth written where a pixel sees only background (scene units).
pub const BACKGROUND_DEPTH: f32 = 1000.0;

/// Scene id of scene `k`.
pub fn scene_id(k: usize) -> String {
    format!("TRAIN/{}/{:04}", ["A", "B", "C"][k % 3], k / 3)
}

fn float3(shape: &[usize], data: &[f32]) -> Vec<u8> {
    let mut b = format!("float\n{}\n", shape.len()).into_bytes();
    for d in shape.iter().rev() {
        b.extend(format!("{d}\n").bytes());
    }
    for v in data {
        b.extend(v.to_le_bytes());
    }
    b
}

fn final_pass(f: &Frame) -> Vec<u8> {
    let (w, h) = (f.width, f.height);
    let mut out = f.rgb.clone();
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let at = |xx: usize| u32::from(f.rgb[3 * (y * w + xx) + c]);
                let (l, r) = (at(x.saturating_sub(1)), at((x + 1).min(w - 1)));
                out[3 * (y * w + x) + c] = ((l + 2 * at(x) + r + 2) / 4) as u8;
            }
        }
    }
    out
}

impl Layout for StaticThings3D {
    fn name(&self) -> &'static str {
        "staticthings3d"
    }

    fn description(&self) -> &'static str {
        "StaticThings3D: clean/final pass PNGs, LMB .float3 depths, world-to-camera poses, shared K"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (w, h) = common::size(spec, (192, 108))?;
        let frames = spec.frames + spec.frames % 2;
        let mut sum = WriteSummary::default();
        for k in 0..spec.scenes {
            let (_, rendered) = common::render(Rig::Stereo, frames, w, h, spec.seed, k, false)?;
            let id = scene_id(k);
            let scale = 1.5 + 0.5 * k as f64;
            let mut gt = GroundTruth::new(out, "staticthings3d", &id, false, "f32");
            for f in &rendered {
                let n = format!("{:04}", 6 + f.group);
                let cam = f.camera;
                let leaf = format!("{id}/{cam}/{n}");
                let png = common::png_rgb(w, h, &f.rgb)?;
                common::write(&out.join(format!("frames_cleanpass/{leaf}.png")), &png)?;
                let fin = common::png_rgb(w, h, &final_pass(f))?;
                common::write(&out.join(format!("frames_finalpass/{leaf}.png")), &fin)?;
                let depth: Vec<f32> = f
                    .depth
                    .data()
                    .iter()
                    .map(
                        |&d| if d > 0.0 { (f64::from(d) * scale) as f32 } else { BACKGROUND_DEPTH },
                    )
                    .collect();
                common::write(
                    &out.join(format!("depths/{leaf}.float3")),
                    &float3(&[h, w], &depth),
                )?;
                // world-to-camera: X_c = R^T X_w - R^T t (t in scene units), stored as f32.
                let r = f.world_from_cam.rotation();
                let t = f.world_from_cam.translation() * scale;
                let rt = r.transpose();
                let tc = -(rt * t);
                let mut e = [0f32; 16];
                for i in 0..3 {
                    for j in 0..3 {
                        e[4 * i + j] = rt[(i, j)] as f32;
                    }
                    e[4 * i + 3] = tc[i] as f32;
                }
                e[15] = 1.0;
                common::write(&out.join(format!("poses/{leaf}.float3")), &float3(&[4, 4], &e))?;
                let kk = f.intrinsics;
                let kf = [
                    kk.fx as f32,
                    0.0,
                    kk.cx as f32,
                    0.0,
                    kk.fy as f32,
                    kk.cy as f32,
                    0.0,
                    0.0,
                    1.0,
                ];
                if cam == "left" {
                    common::write(
                        &out.join(format!("intrinsics/{id}/{n}.float3")),
                        &float3(&[3, 3], &kf),
                    )?;
                    sum.files += 1;
                }
                // Ground truth: the f32 values as stored, the camera-to-world of the stored
                // extrinsic computed exactly in f64.
                let mut g = f.clone();
                g.intrinsics.fx = f64::from(kf[0]);
                g.intrinsics.cx = f64::from(kf[2]);
                g.intrinsics.fy = f64::from(kf[4]);
                g.intrinsics.cy = f64::from(kf[5]);
                let re = nalgebra::Matrix3::from_fn(|i, j| f64::from(e[4 * i + j]));
                let te = nalgebra::Vector3::new(f64::from(e[3]), f64::from(e[7]), f64::from(e[11]));
                let rw = re.transpose();
                let tw = -(rw * te);
                g.world_from_cam = geloc_core::WorldFromCam::from_rt(&rw, &tw)
                    .map_err(|e| LayoutError::InvalidSpec(e.to_string()))?;
                let gdepth: Vec<f32> =
                    depth.iter().map(|&d| if d == BACKGROUND_DEPTH { 0.0 } else { d }).collect();
                gt.add(&format!("{n}_{cam}"), &g, Some(&gdepth))?;
                sum.files += 4;
            }
            sum.files += gt.finish()?;
            sum.scenes += 1;
            sum.frames += rendered.len();
        }
        Ok(sum)
    }
}
