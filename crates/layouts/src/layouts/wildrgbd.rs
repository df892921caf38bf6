//! WildRGB-D raw release (datasets.md §1.5):
//!
//! ```text
//! <out>/<category>/scenes/scene_{k:03}/rgb/{i:05}.png       RGB
//! <out>/<category>/scenes/scene_{k:03}/depth/{i:05}.png     uint16 depth, millimetres, 0 = invalid
//! <out>/<category>/scenes/scene_{k:03}/masks/{i:05}.png     8-bit object mask (255 object, 0 not)
//! <out>/<category>/scenes/scene_{k:03}/metadata             JSON {"K": 9 floats column-major, "w", "h"}
//! <out>/<category>/scenes/scene_{k:03}/cam_poses.txt        "frame_id" + 16 floats: camera-to-world
//!                                                          4x4 row-major, OpenCV axes, metres
//! <out>/<category>/{types.json, nvs_list.json, camera_eval_list.json}
//! ```
//!
//! Scene `k` belongs to category `["bowl", "cup"][k % 2]`. The object mask is every pixel
//! whose ray hits something other than the ground plane. The split lists put the first scene
//! of each category in `val` of `nvs_list.json` and every scene in `train` of
//! `camera_eval_list.json`. Depth in millimetres is `round(z * 1000)` (0 when it does not fit
//! in 16 bits); the ground truth keeps the exact depth, invalid where the PNG holds 0.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use geloc_synth::Rig;

use super::common::{self, num, GroundTruth};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The WildRGB-D writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct WildRgbd;

/// Category of scene `k`.
pub fn category(k: usize) -> &'static str {
    ["bowl", "cup"][k % 2]
}

/// Scene folder name of scene `k`.
pub fn scene_name(k: usize) -> String {
    format!("scene_{k:03}")
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("\"{s}\"")).collect();
    format!("[{}]", quoted.join(", "))
}

impl Layout for WildRgbd {
    fn name(&self) -> &'static str {
        "wildrgbd"
    }

    fn description(&self) -> &'static str {
        "WildRGB-D raw: rgb/depth(mm)/masks PNGs, metadata JSON (column-major K), cam_poses.txt (c2w)"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (w, h) = common::size(spec, (160, 120))?;
        let mut sum = WriteSummary::default();
        let mut per_cat: BTreeMap<&str, Vec<String>> = BTreeMap::new();
        for k in 0..spec.scenes {
            let (scene, frames) =
                common::render(Rig::Orbit, spec.frames, w, h, spec.seed, k, true)?;
            let (cat, name) = (category(k), scene_name(k));
            per_cat.entry(cat).or_default().push(name.clone());
            let id = format!("{cat}/{name}");
            let dir = out.join(cat).join("scenes").join(&name);
            let mut gt = GroundTruth::new(out, "wildrgbd", &id, true, "mm");
            let mut poses = String::new();
            for (i, f) in frames.iter().enumerate() {
                let stem = format!("{i:05}");
                let png = common::png_rgb(w, h, &f.rgb)?;
                common::write(&dir.join(format!("rgb/{stem}.png")), &png)?;
                let mut gdepth = f.depth.data().to_vec();
                let mm: Vec<u16> = gdepth
                    .iter_mut()
                    .map(|d| {
                        let v = (f64::from(*d) * 1000.0).round();
                        if *d > 0.0 && (1.0..=65535.0).contains(&v) {
                            v as u16
                        } else {
                            *d = 0.0;
                            0
                        }
                    })
                    .collect();
                common::write(
                    &dir.join(format!("depth/{stem}.png")),
                    &common::png_gray16(w, h, &mm)?,
                )?;
                let mut mask = vec![0u8; w * h];
                for v in 0..h {
                    for u in 0..w {
                        let ray = scene.camera_ray(i, u as f64, v as f64)?;
                        if scene.cast(&ray).is_some_and(|s| s.object != 0) {
                            mask[v * w + u] = 255;
                        }
                    }
                }
                common::write(
                    &dir.join(format!("masks/{stem}.png")),
                    &common::png_gray8(w, h, &mask)?,
                )?;
                let m = f.world_from_cam.matrix4();
                let _ = write!(poses, "{i}");
                for r in 0..4 {
                    for c in 0..4 {
                        let _ = write!(poses, " {}", num(m[(r, c)]));
                    }
                }
                poses.push('\n');
                gt.add(&stem, f, Some(&gdepth))?;
                sum.files += 3;
            }
            if let Some(f) = frames.first() {
                let k = f.intrinsics;
                // Column-major: K^T flattened row by row.
                let meta = format!(
                    "{{\"K\": [{}, 0.0, 0.0, 0.0, {}, 0.0, {}, {}, 1.0], \"w\": {w}, \"h\": {h}}}",
                    num(k.fx),
                    num(k.fy),
                    num(k.cx),
                    num(k.cy)
                );
                common::write(&dir.join("metadata"), meta.as_bytes())?;
            }
            common::write(&dir.join("cam_poses.txt"), poses.as_bytes())?;
            sum.files += 2 + gt.finish()?;
            sum.scenes += 1;
            sum.frames += frames.len();
        }
        for (cat, scenes) in per_cat {
            let types: Vec<String> =
                scenes.iter().map(|s| format!("\"{s}\": \"single\"")).collect();
            let (val, train) = scenes.split_at(1.min(scenes.len()));
            let files = [
                ("types.json", format!("{{{}}}", types.join(", "))),
                (
                    "nvs_list.json",
                    format!("{{\"train\": {}, \"val\": {}}}", json_list(train), json_list(val)),
                ),
                (
                    "camera_eval_list.json",
                    format!("{{\"train\": {}, \"val\": []}}", json_list(&scenes)),
                ),
            ];
            for (name, text) in files {
                common::write(&out.join(cat).join(name), text.as_bytes())?;
                sum.files += 1;
            }
        }
        Ok(sum)
    }
}
