//! BlendedMVS (also BlendedMVS+ / BlendedMVS++, same per-scene layout) low-res release:
//!
//! ```text
//! <out>/<PID>/blended_images/{id:08}.jpg           RGB
//! <out>/<PID>/blended_images/{id:08}_masked.jpg    RGB, black where the mesh is empty
//! <out>/<PID>/cams/{id:08}_cam.txt                 MVSNet camera (world-to-camera, K, depth range)
//! <out>/<PID>/cams/pair.txt                        10 best source views per reference view
//! <out>/<PID>/rendered_depth_maps/{id:08}.pfm      `Pf` f32 depth, rows bottom-to-top
//! ```
//!
//! `PID` is 24 hex digits: `seq_high` (8) then `seq_low` (16), as DUSt3R's pair file encodes it
//! (`f"{seqh:08x}{seql:016x}"`). Scene 0 gets a `seq_low` divisible by 10 (DUSt3R's validation
//! rule), the others not. Scene `k` is in model units: the synthetic metres times
//! `1.5 + 0.5 k` (BlendedMVS is not metric), applied to translations and depths. PFM byte
//! order alternates: little-endian (negative scale) for even scenes, big-endian for odd ones.
//! The second camera of every scene gets a depth line with `DEPTH_MIN <= 0` (the BlendedMVS
//! README warns that some cameras have such ranges). Intrinsics are written in the OpenCV
//! pixel-centre convention (as DUSt3R's `preprocess_blendedMVS.py` consumes them).

use std::fmt::Write as _;
use std::path::Path;

use geloc_synth::{Frame, Rig};

use super::common::{self, num, GroundTruth};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The BlendedMVS writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct BlendedMvs;

/// The 24-hex scene id of scene `k`.
pub fn pid(k: usize) -> String {
    let seq_high = 0x5a0b_0000u64 + k as u64;
    let seq_low = 1000 + 7 * k as u64;
    format!("{seq_high:08x}{seq_low:016x}")
}

/// Units per synthetic metre of scene `k`.
pub fn model_scale(k: usize) -> f64 {
    1.5 + 0.5 * k as f64
}

fn cam_txt(frame: &Frame, scale: f64, depth: &[f32], weird_range: bool) -> String {
    // geloc stores world_from_cam (X_w = R X_c + t); MVSNet wants world-to-camera
    // X_c = R^T X_w - R^T t, here with t in model units.
    let r = frame.world_from_cam.rotation();
    let t = frame.world_from_cam.translation() * scale;
    let rt = r.transpose();
    let tc = -(rt * t);
    let mut s = String::from("extrinsic\n");
    for i in 0..3 {
        let _ = writeln!(
            s,
            "{} {} {} {}",
            num(rt[(i, 0)]),
            num(rt[(i, 1)]),
            num(rt[(i, 2)]),
            num(tc[i])
        );
    }
    s.push_str("0 0 0 1\n\nintrinsic\n");
    let k = frame.intrinsics;
    let _ = writeln!(s, "{} 0 {}", num(k.fx), num(k.cx));
    let _ = writeln!(s, "0 {} {}", num(k.fy), num(k.cy));
    s.push_str("0 0 1\n\n");
    let valid = depth.iter().filter(|&&d| d > 0.0);
    let lo = valid.clone().fold(f32::INFINITY, |a, &b| a.min(b));
    let hi = valid.fold(0.0f32, |a, &b| a.max(b));
    let (lo, hi) = if lo.is_finite() { (f64::from(lo), f64::from(hi)) } else { (1.0, 2.0) };
    if weird_range {
        let _ = writeln!(s, "{} {} 192 0", num(-lo), num((hi + lo) / 191.0));
    } else {
        let _ = writeln!(s, "{} {} 192 {}", num(lo), num((hi - lo) / 191.0), num(hi));
    }
    s
}

fn pfm(w: usize, h: usize, depth: &[f32], little_endian: bool) -> Vec<u8> {
    let scale = if little_endian { "-1.000000" } else { "1.000000" };
    let mut b = format!("Pf\n{w} {h}\n{scale}\n").into_bytes();
    for r in (0..h).rev() {
        for &v in &depth[r * w..(r + 1) * w] {
            b.extend(if little_endian { v.to_le_bytes() } else { v.to_be_bytes() });
        }
    }
    b
}

fn pair_txt(frames: &[Frame]) -> String {
    let mut s = format!("{}\n", frames.len());
    for (i, a) in frames.iter().enumerate() {
        let za = a.world_from_cam.rotation().column(2).into_owned();
        let mut cands: Vec<(usize, f64)> = frames
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(j, b)| {
                let zb = b.world_from_cam.rotation().column(2).into_owned();
                (j, 1000.0 * (za.dot(&zb) + 1.0))
            })
            .collect();
        cands.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
        cands.truncate(10);
        let _ = writeln!(s, "{i}");
        let _ = write!(s, "{}", cands.len());
        for (j, sc) in cands {
            let _ = write!(s, " {j} {sc:.3}");
        }
        s.push('\n');
    }
    s
}

impl Layout for BlendedMvs {
    fn name(&self) -> &'static str {
        "blendedmvs"
    }

    fn description(&self) -> &'static str {
        "BlendedMVS low-res: blended_images JPG, rendered_depth_maps PFM, MVSNet cams, pair.txt"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (w, h) = common::size(spec, (192, 144))?;
        let mut sum = WriteSummary::default();
        for k in 0..spec.scenes {
            let (_, frames) =
                common::render(Rig::Scattered, spec.frames, w, h, spec.seed, k, true)?;
            let id = pid(k);
            let dir = out.join(&id);
            let scale = model_scale(k);
            let mut gt = GroundTruth::new(out, "blendedmvs", &id, false, "f32");
            for (i, f) in frames.iter().enumerate() {
                let name = format!("{i:08}");
                let depth: Vec<f32> =
                    f.depth.data().iter().map(|&d| (f64::from(d) * scale) as f32).collect();
                let jpg = common::jpeg_rgb(w, h, &f.rgb, 95)?;
                common::write(&dir.join(format!("blended_images/{name}.jpg")), &jpg)?;
                let mut masked = f.rgb.clone();
                for (p, &d) in depth.iter().enumerate() {
                    if d <= 0.0 {
                        masked[3 * p..3 * p + 3].fill(0);
                    }
                }
                let mjpg = common::jpeg_rgb(w, h, &masked, 95)?;
                common::write(&dir.join(format!("blended_images/{name}_masked.jpg")), &mjpg)?;
                let cam = cam_txt(f, scale, &depth, i == 1);
                common::write(&dir.join(format!("cams/{name}_cam.txt")), cam.as_bytes())?;
                common::write(
                    &dir.join(format!("rendered_depth_maps/{name}.pfm")),
                    &pfm(w, h, &depth, k % 2 == 0),
                )?;
                let mut scaled = f.clone();
                let r = f.world_from_cam.rotation();
                let t = f.world_from_cam.translation() * scale;
                scaled.world_from_cam = geloc_core::WorldFromCam::from_rt(&r, &t)
                    .map_err(|e| LayoutError::InvalidSpec(e.to_string()))?;
                gt.add(&name, &scaled, Some(&depth))?;
                sum.files += 4;
            }
            common::write(&dir.join("cams/pair.txt"), pair_txt(&frames).as_bytes())?;
            sum.files += 1 + gt.finish()?;
            sum.scenes += 1;
            sum.frames += frames.len();
        }
        Ok(sum)
    }
}
