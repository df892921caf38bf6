//! Habitat as DUSt3R's renderer (`datasets_preprocess/habitat/preprocess_habitat.py`) leaves
//! it: per scene directory (the relative path of its `metadata.json`), five views per batch:
//!
//! ```text
//! <out>/habitat-test-scenes/synth_{k:02}/{batch:06}_{view}.jpeg               RGB, view 1..5
//! <out>/habitat-test-scenes/synth_{k:02}/{batch:06}_{view}_depth.exr          half-float z-depth
//! <out>/habitat-test-scenes/synth_{k:02}/{batch:06}_{view}_camera_params.json K, size, pose
//! <out>/Habitat_all_scenes.txt                                                "relpath/batch" keys
//! ```
//!
//! `_camera_params.json` holds `camera_intrinsics` (3x3, OpenCV pixel-centre convention: the
//! renderer already applied the colmap-to-OpenCV -0.5 shift), `size` `[W, H]`, `R_cam2world`
//! (3x3) and `t_cam2world` (3): camera-to-world, OpenCV camera axes, metres. The frame count is
//! rounded up to whole batches of 5. The train / val sub-scene lists of `find_scenes.py`
//! (`Habitat_{n}_scenes_{split}.txt`, n >= 1000) are not written: `find_scenes.py` skips them
//! when there are fewer sub-scenes than n, as here.

use std::fmt::Write as _;
use std::path::Path;

use geloc_synth::{Frame, Rig};

use super::common::{self, num, GroundTruth};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The Habitat writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct Habitat;

/// Relative directory of scene `k`.
pub fn scene_dir(k: usize) -> String {
    format!("habitat-test-scenes/synth_{k:02}")
}

fn camera_json(f: &Frame) -> String {
    let k = f.intrinsics;
    let r = f.world_from_cam.rotation();
    let t = f.world_from_cam.translation();
    let mut s = String::from("{\"camera_intrinsics\": ");
    let _ = write!(
        s,
        "[[{}, 0.0, {}], [0.0, {}, {}], [0.0, 0.0, 1.0]], ",
        num(k.fx),
        num(k.cx),
        num(k.fy),
        num(k.cy)
    );
    let _ = write!(s, "\"size\": [{}, {}], \"R_cam2world\": [", f.width, f.height);
    for i in 0..3 {
        let sep = if i < 2 { ", " } else { "" };
        let _ = write!(s, "[{}, {}, {}]{sep}", num(r[(i, 0)]), num(r[(i, 1)]), num(r[(i, 2)]));
    }
    let _ = write!(s, "], \"t_cam2world\": [{}, {}, {}]}}", num(t[0]), num(t[1]), num(t[2]));
    s
}

impl Layout for Habitat {
    fn name(&self) -> &'static str {
        "habitat"
    }

    fn description(&self) -> &'static str {
        "Habitat (DUSt3R renderer output): {batch}_{view}.jpeg, half-float _depth.exr, _camera_params.json"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (w, h) = common::size(spec, (128, 128))?;
        let batches = spec.frames.div_ceil(5);
        let mut sum = WriteSummary::default();
        let mut all = String::new();
        for k in 0..spec.scenes {
            let (_, frames) =
                common::render(Rig::Scattered, batches * 5, w, h, spec.seed, k, false)?;
            let rel = scene_dir(k);
            let dir = out.join(&rel);
            let mut gt = GroundTruth::new(out, "habitat", &rel, true, "f16");
            for (i, f) in frames.iter().enumerate() {
                let (batch, view) = (i / 5, i % 5 + 1);
                if view == 1 {
                    let _ = writeln!(all, "{rel}/{batch:06}");
                }
                let id = format!("{batch:06}_{view}");
                let jpg = common::jpeg_rgb(w, h, &f.rgb, 95)?;
                common::write(&dir.join(format!("{id}.jpeg")), &jpg)?;
                let exr = common::exr_grey(w, h, f.depth.data(), true)?;
                common::write(&dir.join(format!("{id}_depth.exr")), &exr)?;
                common::write(
                    &dir.join(format!("{id}_camera_params.json")),
                    camera_json(f).as_bytes(),
                )?;
                gt.add(&id, f, Some(f.depth.data()))?;
                sum.files += 3;
            }
            sum.files += gt.finish()?;
            sum.scenes += 1;
            sum.frames += frames.len();
        }
        common::write(&out.join("Habitat_all_scenes.txt"), all.as_bytes())?;
        sum.files += 1;
        Ok(sum)
    }
}
