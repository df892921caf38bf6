//! RealEstate10K: the released camera files plus frames as a user extracts them from the
//! videos (the layout the `realestate10k` ingest adapter reads):
//!
//! ```text
//! <out>/<split>/<clip_id>.txt                              URL line, then one line per frame
//! <out>/frames/<split>/<clip_id>/<timestamp_us>.jpg         the frame at that timestamp
//! ```
//!
//! A camera line is `timestamp_us fx/W fy/H cx/W cy/H 0 0` followed by the row-major 3x4
//! world-to-camera `[R | t]` (OpenCV axes). The normalised principal point is measured from
//! the image corner (`cx/W = 0.5` is the centre), so a pixel-centre `cx` is written as
//! `(cx + 0.5) / W`. Scene `k` is clip `{0x5e10_0000_0000_0000 + k:016x}` of split `train`
//! (even `k`) or `test` (odd `k`); frames are 1/30 s apart from 1 s. RealEstate10K has no
//! depth: the ground truth still carries the exact synthetic depth (for tests of a
//! user-supplied depth folder), and flags every frame non-metric.

use std::fmt::Write as _;
use std::path::Path;

use geloc_synth::Rig;

use super::common::{self, num, GroundTruth};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The RealEstate10K writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealEstate10K;

/// `(split, clip id)` of scene `k`.
pub fn clip(k: usize) -> (&'static str, String) {
    let split = if k % 2 == 0 { "train" } else { "test" };
    (split, format!("{:016x}", 0x5e10_0000_0000_0000u64 + k as u64))
}

/// Timestamp (µs) of frame `i`.
pub fn timestamp_us(i: usize) -> u64 {
    1_000_000 + (i as u64 * 1_000_000).div_ceil(30)
}

impl Layout for RealEstate10K {
    fn name(&self) -> &'static str {
        "realestate10k"
    }

    fn description(&self) -> &'static str {
        "RealEstate10K camera .txt files (normalised K, 3x4 world-to-camera) + extracted JPEG frames"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (w, h) = common::size(spec, (192, 108))?;
        let mut sum = WriteSummary::default();
        for k in 0..spec.scenes {
            let (_, frames) = common::render(Rig::Walk, spec.frames, w, h, spec.seed, k, false)?;
            let (split, id) = clip(k);
            let scene = format!("{split}/{id}");
            let mut txt = format!("https://www.youtube.com/watch?v=synthetic{k:04}\n");
            let mut gt = GroundTruth::new(out, "realestate10k", &scene, false, "none");
            for (i, f) in frames.iter().enumerate() {
                let ts = timestamp_us(i);
                let kk = f.intrinsics;
                let (wf, hf) = (w as f64, h as f64);
                let _ = write!(
                    txt,
                    "{ts} {} {} {} {} 0 0",
                    num(kk.fx / wf),
                    num(kk.fy / hf),
                    num((kk.cx + 0.5) / wf),
                    num((kk.cy + 0.5) / hf)
                );
                // world-to-camera: X_c = R^T X_w - R^T t.
                let rt = f.world_from_cam.rotation().transpose();
                let tc = -(rt * f.world_from_cam.translation());
                for r in 0..3 {
                    let _ = write!(
                        txt,
                        " {} {} {} {}",
                        num(rt[(r, 0)]),
                        num(rt[(r, 1)]),
                        num(rt[(r, 2)]),
                        num(tc[r])
                    );
                }
                txt.push('\n');
                let jpg = common::jpeg_rgb(w, h, &f.rgb, 90)?;
                common::write(&out.join(format!("frames/{scene}/{ts}.jpg")), &jpg)?;
                gt.add(&ts.to_string(), f, Some(f.depth.data()))?;
                sum.files += 1;
            }
            common::write(&out.join(format!("{scene}.txt")), txt.as_bytes())?;
            sum.files += 1 + gt.finish()?;
            sum.scenes += 1;
            sum.frames += frames.len();
        }
        Ok(sum)
    }
}
