//! CO3Dv2 raw release layout (facebookresearch/co3d README, `co3d/dataset/data_types.py`):
//!
//! ```text
//! <out>/<category>/frame_annotations.jgz       gzip JSON list[FrameAnnotation]
//! <out>/<category>/sequence_annotations.jgz    gzip JSON list[SequenceAnnotation]
//! <out>/<category>/set_lists/set_lists_fewview_train.json
//! <out>/<category>/<seq>/images/frameNNNNNN.jpg                (NNNNNN = frame_number + 1)
//! <out>/<category>/<seq>/depths/frameNNNNNN.jpg.geometric.png  16-bit, float16 bit patterns
//! <out>/<category>/<seq>/depth_masks/frameNNNNNN.png           8-bit, 255 = valid depth
//! <out>/<category>/<seq>/masks/frameNNNNNN.png                 8-bit foreground probability
//! ```
//!
//! Forward conversion (written here from the docs, not shared with the reader): the OpenCV
//! world-to-camera `(R_cv, t_cv)` becomes PyTorch3D axes with `D = diag(-1, -1, 1)` and
//! row-vector form, `R = (D R_cv)^T`, `T = D t_cv` (so `X_cam = X_world @ R + T`). Intrinsics
//! are NDC: PyTorch3D screen space has its origin at the top-left pixel *corner*, so the
//! screen principal point is `cx + 0.5`; `f_ndc = fx / s_x`, `p_ndc = (W/2 - (cx + 0.5)) / s_x`
//! with `s = min(W, H)/2` for `ndc_isotropic` and `s = (W/2, H/2)` for
//! `ndc_norm_image_bounds`. Even frames use `ndc_isotropic` (CO3Dv2), odd frames
//! `ndc_norm_image_bounds`, so readers must honour the per-frame field. Depth is written as
//! `f16(depth / scale_adjustment)` with `scale_adjustment` 1.0 in scene 0 and 0.5 in the
//! others. Pixels without depth get a bogus raw value 1.0 and depth-mask 0, so a reader that
//! ignores the depth mask fails the round trip. World units are the synthetic metres, but
//! CO3D is not metric (SfM units), so the ground truth says `metric = false`.

use std::io::Write;
use std::path::Path;

use geloc_synth::{Rig, Scene, SceneSpec};
use serde_json::json;

use super::common::{
    cam_from_world_rt, jpeg_rgb, k4, m4, png_gray16, png_gray8, scene_seed, write, write_gt_depth,
    write_gt_scene, GtFrame, GtScene,
};
use crate::{Layout, LayoutError, LayoutSpec, WriteSummary};

/// The CO3Dv2 writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct Co3d;

/// Category all synthetic sequences are written under.
pub const CATEGORY: &str = "teddybear";

/// Sequence name of scene `k`.
pub fn sequence_name(k: usize) -> String {
    format!("{}_{}_{}", 100 + k, 1000 + 7 * k, 2000 + 13 * k)
}

fn gzip_json(v: &serde_json::Value) -> Result<Vec<u8>, LayoutError> {
    let bytes = serde_json::to_vec(v)
        .map_err(|e| LayoutError::Encode { what: "CO3D JSON", detail: e.to_string() })?;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    let io = |e: std::io::Error| LayoutError::Encode { what: "gzip", detail: e.to_string() };
    enc.write_all(&bytes).map_err(io)?;
    enc.finish().map_err(io)
}

impl Layout for Co3d {
    fn name(&self) -> &'static str {
        "co3d"
    }

    fn description(&self) -> &'static str {
        "CO3Dv2 raw: frame_annotations.jgz (PyTorch3D R,T, NDC intrinsics), f16-bits depth PNGs, depth masks, set lists"
    }

    fn write(&self, spec: &LayoutSpec, out: &Path) -> Result<WriteSummary, LayoutError> {
        let (width, height) = (spec.width.unwrap_or(240), spec.height.unwrap_or(320));
        let cat_dir = out.join(CATEGORY);
        let mut frame_annos = Vec::new();
        let mut seq_annos = Vec::new();
        let mut train = Vec::new();
        let mut test = Vec::new();
        let mut summary = WriteSummary::default();
        for k in 0..spec.scenes {
            let seq = sequence_name(k);
            let scene = Scene::generate(&SceneSpec::new(
                Rig::Orbit,
                spec.frames,
                width,
                height,
                scene_seed(spec.seed, k),
            ))?;
            let frames = scene.render_all()?;
            let scale_adjustment = if k == 0 { 1.0 } else { 0.5 };
            let scene_id = format!("{CATEGORY}/{seq}");
            let mut gt =
                GtScene { dataset: "co3d", scene: scene_id.clone(), metric: false, frames: vec![] };
            for (i, f) in frames.iter().enumerate() {
                let stem = format!("frame{:06}", i + 1);
                let img_rel = format!("{CATEGORY}/{seq}/images/{stem}.jpg");
                let depth_rel = format!("{CATEGORY}/{seq}/depths/{stem}.jpg.geometric.png");
                let dmask_rel = format!("{CATEGORY}/{seq}/depth_masks/{stem}.png");
                let mask_rel = format!("{CATEGORY}/{seq}/masks/{stem}.png");
                write(&out.join(&img_rel), &jpeg_rgb(f.width, f.height, &f.rgb, 90)?)?;
                let d = f.depth.data();
                let bits: Vec<u16> = d
                    .iter()
                    .map(|&z| {
                        let raw = if z > 0.0 { f64::from(z) / scale_adjustment } else { 1.0 };
                        half::f16::from_f64(raw).to_bits()
                    })
                    .collect();
                write(&out.join(&depth_rel), &png_gray16(f.width, f.height, &bits)?)?;
                let dmask: Vec<u8> = d.iter().map(|&z| if z > 0.0 { 255 } else { 0 }).collect();
                write(&out.join(&dmask_rel), &png_gray8(f.width, f.height, &dmask)?)?;
                write(&out.join(&mask_rel), &png_gray8(f.width, f.height, &dmask)?)?;
                summary.files += 4;

                // Ground truth is the exact rendered depth; the reader's value differs from it
                // by the float16 quantisation only.
                let gt_depth: Vec<f32> = d.to_vec();
                let depth_name = write_gt_depth(out, &scene_id, i, &gt_depth)?;

                let (r_cv, t_cv) = cam_from_world_rt(&f.world_from_cam);
                let dg = [-1.0, -1.0, 1.0];
                let mut r = [[0.0; 3]; 3];
                for (i_, row) in r.iter_mut().enumerate() {
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = dg[j] * r_cv[j][i_];
                    }
                }
                let t = [dg[0] * t_cv[0], dg[1] * t_cv[1], dg[2] * t_cv[2]];
                let isotropic = i % 2 == 0;
                let (w2, h2) = (f.width as f64 / 2.0, f.height as f64 / 2.0);
                let (sx, sy) = if isotropic { (w2.min(h2), w2.min(h2)) } else { (w2, h2) };
                let kk = &f.intrinsics;
                let focal = [kk.fx / sx, kk.fy / sy];
                let pp = [(w2 - (kk.cx + 0.5)) / sx, (h2 - (kk.cy + 0.5)) / sy];
                frame_annos.push(json!({
                    "sequence_name": seq,
                    "frame_number": i,
                    "frame_timestamp": i as f64 / 30.0,
                    "image": {"path": img_rel, "size": [f.height, f.width]},
                    "depth": {"path": depth_rel, "scale_adjustment": scale_adjustment,
                              "mask_path": dmask_rel},
                    "mask": {"path": mask_rel, "mass": dmask.iter().filter(|&&m| m > 0).count() as f64},
                    "viewpoint": {
                        "R": r, "T": t, "focal_length": focal, "principal_point": pp,
                        "intrinsics_format": if isotropic { "ndc_isotropic" } else { "ndc_norm_image_bounds" },
                    },
                    "meta": {}
                }));
                let entry = json!([seq, i, img_rel]);
                if i % 4 == 3 {
                    test.push(entry);
                } else {
                    train.push(entry);
                }
                gt.frames.push(GtFrame {
                    frame_id: format!("{i:06}"),
                    width: f.width,
                    height: f.height,
                    k: k4(kk),
                    world_from_cam: m4(&f.world_from_cam),
                    depth_f32: Some(depth_name),
                    depth_tolerance: "f16",
                });
                summary.frames += 1;
            }
            seq_annos.push(json!({
                "sequence_name": seq,
                "category": CATEGORY,
                "video": {"path": format!("{CATEGORY}/{seq}/video.mp4"), "length": frames.len() as f64 / 30.0},
                "point_cloud": {"path": format!("{CATEGORY}/{seq}/pointcloud.ply"),
                                "quality_score": 1.0, "n_points": 0},
                "viewpoint_quality_score": 0.9 - 0.1 * (k % 3) as f64,
            }));
            write_gt_scene(out, &gt)?;
            summary.scenes += 1;
        }
        write(&cat_dir.join("frame_annotations.jgz"), &gzip_json(&json!(frame_annos))?)?;
        write(&cat_dir.join("sequence_annotations.jgz"), &gzip_json(&json!(seq_annos))?)?;
        let set_list = json!({"train": train, "val": [], "test": test});
        let bytes = serde_json::to_vec(&set_list)
            .map_err(|e| LayoutError::Encode { what: "set list", detail: e.to_string() })?;
        write(&cat_dir.join("set_lists").join("set_lists_fewview_train.json"), &bytes)?;
        summary.files += 3;
        Ok(summary)
    }
}
