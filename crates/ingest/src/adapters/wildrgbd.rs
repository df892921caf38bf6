//! WildRGB-D raw release (datasets.md §1.5).
//!
//! ```text
//! <root>/<category>/scenes/<scene>/rgb/{i:05}.png      colour
//! <root>/<category>/scenes/<scene>/depth/{i:05}.png    uint16 millimetres, 0 = invalid
//! <root>/<category>/scenes/<scene>/masks/{i:05}.png    8-bit object mask
//! <root>/<category>/scenes/<scene>/metadata            JSON: "K" (9 floats, column-major), "w", "h"
//! <root>/<category>/scenes/<scene>/cam_poses.txt       frame_id + 16 floats: camera-to-world 4x4
//! <root>/<category>/{nvs_list,camera_eval_list}.json   {"train": [...], "val": [...]}
//! ```
//!
//! DUSt3R's preprocessed layout (`preprocess_wildrgbd.py` output) is read too:
//! `<root>/<category>/<seq>/{rgb/{i:05}.jpg, depth/{i:05}.png (mm), masks/{i:05}.png,
//! metadata/{i:05}.npz}` with npz keys `camera_intrinsics` (3x3, pixel-centre, after the crop
//! and rescale) and `camera_pose` (camera-to-world 4x4); scene id `<category>/<seq>`.
//!
//! Scene id `<category>/<scene>`; frames are the rows of `cam_poses.txt`, frame id `{i:05}`.
//! `K = reshape(3, 3).T`, taken as pixel-centre (as DUSt3R's preprocessing uses it). Poses are
//! camera-to-world with OpenCV axes (README), metres; depth is millimetres / 1000 (metric).
//! Masks: by default the depth is delivered whole; [`WildRgbd::masked`] applies DUSt3R's
//! `mask_bg=True` rule (depth kept where `mask / 255 > 0.1`). [`dust3r_split`] gives DUSt3R's
//! train / test scene sets of a category.

use std::collections::BTreeSet;
use std::path::Path;

use geloc_core::convert::extrinsics::{world_from_cam_row_major_4x4, PoseDirection};
use geloc_core::Intrinsics;
use nalgebra::Matrix3;

use super::common::{
    apply_mask, depth_png16, found_scenes, load_rgb_complete, npz_f64s, open_npz, require_dir,
    scene_ref, send_frames, stems_with_suffix, subdirs, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::error::{ErrorKind, Format, FormatError};
use crate::limits::{read_text, Limits};

const NAME: &str = "wildrgbd";

/// The WildRGB-D adapter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WildRgbd {
    /// Zero depth outside the object mask (DUSt3R's `mask_bg=True`).
    pub mask_background: bool,
}

impl WildRgbd {
    /// The adapter applying the object masks to depth.
    pub fn masked() -> Self {
        Self { mask_background: true }
    }
}

/// The `metadata` file: row-major pixel K and the frame size.
#[derive(Debug, Clone, PartialEq)]
pub struct Metadata {
    /// K, row-major (the file's column-major list transposed).
    pub k: [[f64; 3]; 3],
    /// Width.
    pub w: u32,
    /// Height.
    pub h: u32,
}

/// Parses `metadata`.
pub fn parse_metadata(text: &str) -> Result<Metadata, ErrorKind> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| ErrorKind::decode("JSON", e))?;
    let kv: Vec<f64> = v
        .get("K")
        .and_then(|k| k.as_array())
        .ok_or_else(|| ErrorKind::Invalid("no \"K\" array".into()))?
        .iter()
        .map(|x| x.as_f64().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| ErrorKind::Invalid("\"K\" holds a non-number".into()))?;
    if kv.len() != 9 {
        return Err(ErrorKind::Invalid(format!("\"K\" has {} values, expected 9", kv.len())));
    }
    let dim = |key: &str| {
        v.get(key)
            .and_then(|x| x.as_u64())
            .and_then(|x| u32::try_from(x).ok())
            .filter(|&x| x > 0)
            .ok_or_else(|| ErrorKind::Invalid(format!("\"{key}\" is not a positive integer")))
    };
    // Column-major: element (r, c) is kv[c * 3 + r].
    let k = [0, 1, 2].map(|r| [0, 1, 2].map(|c| kv[c * 3 + r]));
    Ok(Metadata { k, w: dim("w")?, h: dim("h")? })
}

/// Parses `cam_poses.txt`: rows `frame_id` + 16 numbers, returned as (id, row-major 4x4).
pub fn parse_cam_poses(text: &str, limits: &Limits) -> Result<Vec<(u64, [f64; 16])>, ErrorKind> {
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        limits.check_items("cam_poses.txt rows", out.len() as u64 + 1)?;
        let toks: Vec<&str> = l.split_ascii_whitespace().collect();
        if toks.len() != 17 {
            return Err(ErrorKind::line(i + 1, format!("{} values, expected 17", toks.len())));
        }
        let id: f64 = toks[0].parse().map_err(|_| ErrorKind::line(i + 1, "bad frame id"))?;
        if id < 0.0 || id.fract() != 0.0 || id > 1e12 {
            return Err(ErrorKind::line(
                i + 1,
                format!("frame id {id} is not a non-negative integer"),
            ));
        }
        let mut m = [0.0; 16];
        for (j, t) in toks[1..].iter().enumerate() {
            m[j] =
                t.parse().map_err(|_| ErrorKind::line(i + 1, format!("{t:?} is not a number")))?;
        }
        out.push((id as u64, m));
    }
    Ok(out)
}

fn read_json_list(path: &Path, limits: &Limits) -> Result<(Vec<String>, Vec<String>), FormatError> {
    let text = read_text(path, Format::Json, limits)?;
    let err = |k| FormatError::new(path, Format::Json, k);
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| err(ErrorKind::decode("JSON", e)))?;
    let list = |key: &str| -> Vec<String> {
        v.get(key)
            .and_then(|a| a.as_array())
            .map(|a| a.iter().filter_map(|s| s.as_str().map(str::to_owned)).collect())
            .unwrap_or_default()
    };
    Ok((list("train"), list("val")))
}

/// DUSt3R's split of a category (`preprocess_wildrgbd.py`): train = the intersection of the
/// `train` lists of `nvs_list.json` and `camera_eval_list.json`, test = every listed scene
/// not in train. Both sorted.
pub fn dust3r_split(
    category_dir: &Path,
    limits: &Limits,
) -> Result<(Vec<String>, Vec<String>), FormatError> {
    let (a_train, a_val) = read_json_list(&category_dir.join("nvs_list.json"), limits)?;
    let (b_train, b_val) = read_json_list(&category_dir.join("camera_eval_list.json"), limits)?;
    let bt: BTreeSet<&String> = b_train.iter().collect();
    let train: BTreeSet<String> = a_train.iter().filter(|s| bt.contains(s)).cloned().collect();
    let all: BTreeSet<String> =
        a_train.into_iter().chain(a_val).chain(b_train).chain(b_val).collect();
    let test = all.difference(&train).cloned().collect();
    Ok((train.into_iter().collect(), test))
}

impl Adapter for WildRgbd {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "WildRGB-D raw: rgb, uint16 mm depth, masks, metadata K (column-major), cam_poses.txt c2w (metric)"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let mut scenes = Vec::new();
        for (cat, cdir) in subdirs(root)? {
            let sdir = cdir.join("scenes");
            if !sdir.is_dir() {
                for (seq, qdir) in subdirs(&cdir)? {
                    if qdir.join("metadata").is_dir() {
                        scenes.push(scene_ref(NAME, root, format!("{cat}/{seq}")));
                    }
                }
                continue;
            }
            for (scene, _) in subdirs(&sdir)? {
                scenes.push(scene_ref(NAME, root, format!("{cat}/{scene}")));
            }
        }
        found_scenes(NAME, root, scenes, "no <category>/scenes/<scene> folders")
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let (cat, name) = scene.name.split_once('/').unwrap_or(("", &scene.name));
        let processed = scene.root.join(cat).join(name);
        if processed.join("metadata").is_dir() {
            return self.read_processed(scene, &processed, limits, sink);
        }
        let dir = scene.root.join(cat).join("scenes").join(name);
        let poses_path = dir.join("cam_poses.txt");
        if !poses_path.is_file() {
            return Err(AdapterError::Missing {
                path: poses_path,
                what: "WildRGB-D cam_poses.txt",
            });
        }
        let text = read_text(&poses_path, Format::Text, limits)?;
        let mut poses = parse_cam_poses(&text, limits)
            .map_err(|k| FormatError::new(&poses_path, Format::Text, k))?;
        poses.sort_by_key(|p| p.0);
        let meta_path = dir.join("metadata");
        if !meta_path.is_file() {
            return Err(AdapterError::Missing {
                path: meta_path,
                what: "WildRGB-D metadata (intrinsics)",
            });
        }
        let meta = parse_metadata(&read_text(&meta_path, Format::Json, limits)?)
            .map_err(|k| FormatError::new(&meta_path, Format::Json, k))?;
        let k = Intrinsics::from_matrix(&Matrix3::from_fn(|r, c| meta.k[r][c]))
            .map_err(|source| AdapterError::Core { path: meta_path.clone(), source })?;
        let frames = poses.into_iter().map(|(id, m)| (format!("{id:05}"), m));
        send_frames(&scene.name, frames, sink, |stem, m| {
            self.view(scene, &dir, stem, &m, k, &meta, limits)
        });
        Ok(())
    }
}

impl WildRgbd {
    fn read_processed(
        &self,
        scene: &SceneRef,
        dir: &Path,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let frames = stems_with_suffix(&dir.join("metadata"), ".npz")?.into_iter().map(|i| (i, ()));
        send_frames(&scene.name, frames, sink, |id, ()| {
            self.processed_view(scene, dir, id, limits)
        });
        Ok(())
    }

    fn processed_view(
        &self,
        scene: &SceneRef,
        dir: &Path,
        stem: &str,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let npz_path = dir.join(format!("metadata/{stem}.npz"));
        let mut z = open_npz(&npz_path, limits)?;
        let kv = npz_f64s::<9>(&mut z, "camera_intrinsics", &npz_path)?;
        let pv = npz_f64s::<16>(&mut z, "camera_pose", &npz_path)?;
        let bad = |e: geloc_core::CoreError| {
            Fault::new(&npz_path, "invalid_camera", format!("{}: {e}", npz_path.display()))
        };
        let k = Intrinsics::from_matrix(&Matrix3::from_row_slice(&kv)).map_err(bad)?;
        let pose = world_from_cam_row_major_4x4(PoseDirection::CamToWorld, &pv).map_err(bad)?;
        let img_path = dir.join(format!("rgb/{stem}.jpg"));
        let (rgb, w, h) = load_rgb_complete(&img_path, limits)?;
        let meta = Metadata { k: [[0.0; 3]; 3], w, h };
        self.finish_view(scene, dir, stem, rgb, (w, h), k, pose, &meta, img_path, limits)
    }

    #[allow(clippy::too_many_arguments)]
    fn view(
        &self,
        scene: &SceneRef,
        dir: &Path,
        stem: &str,
        m: &[f64; 16],
        k: Intrinsics,
        meta: &Metadata,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        let poses_path = dir.join("cam_poses.txt");
        let pose = world_from_cam_row_major_4x4(PoseDirection::CamToWorld, m).map_err(|e| {
            Fault::new(
                &poses_path,
                "invalid_pose",
                format!("{}: frame {stem}: {e}", poses_path.display()),
            )
        })?;
        let img_path = dir.join(format!("rgb/{stem}.png"));
        let (rgb, w, h) = load_rgb_complete(&img_path, limits)?;
        self.finish_view(scene, dir, stem, rgb, (w, h), k, pose, meta, img_path, limits)
    }

    /// Size check, depth (mm PNG), optional mask: shared by both layouts.
    #[allow(clippy::too_many_arguments)]
    fn finish_view(
        &self,
        scene: &SceneRef,
        dir: &Path,
        stem: &str,
        rgb: crate::adapter::RgbImage,
        (w, h): (u32, u32),
        k: Intrinsics,
        pose: geloc_core::WorldFromCam,
        meta: &Metadata,
        img_path: std::path::PathBuf,
        limits: &Limits,
    ) -> Result<RawView, Fault> {
        if (meta.w, meta.h) != (w, h) {
            return Err(Fault::new(
                &img_path,
                "size_mismatch",
                format!(
                    "{}: image {w}x{h}, metadata says {}x{}",
                    img_path.display(),
                    meta.w,
                    meta.h
                ),
            ));
        }
        let depth_path = dir.join(format!("depth/{stem}.png"));
        if !depth_path.is_file() {
            return Err(Fault::new(&depth_path, "missing_depth", "depth PNG not found"));
        }
        let mut depth = depth_png16(&depth_path, (w, h), 0.001, limits)?;
        if self.mask_background {
            let mask_path = dir.join(format!("masks/{stem}.png"));
            let keep = |m: u8| f64::from(m) / 255.0 > 0.1;
            apply_mask(&mut depth, &mask_path, (w, h), "bad_mask", keep, limits)?;
        }
        Ok(RawView {
            dataset: NAME,
            scene: scene.name.clone(),
            frame_id: stem.to_owned(),
            rgb,
            width: w,
            height: h,
            depth: Some(depth),
            depth_source: DepthSource::Dataset,
            intrinsics: k,
            world_from_cam: pose,
            metric: true,
            has_depth: true,
            source: img_path,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn column_major_k_and_pose_rows() {
        let m =
            parse_metadata(r#"{"K": [500, 0, 0, 0, 501, 0, 319.5, 239.5, 1], "w": 640, "h": 480}"#)
                .unwrap();
        assert_eq!(m.k, [[500.0, 0.0, 319.5], [0.0, 501.0, 239.5], [0.0, 0.0, 1.0]]);
        assert!(parse_metadata(r#"{"K": [1, 2], "w": 1, "h": 1}"#).is_err());
        assert!(parse_metadata(r#"{"K": [1,0,0,0,1,0,0,0,1], "w": 0, "h": 1}"#).is_err());
        let l = Limits::default();
        let p = parse_cam_poses("0 1 0 0 0 0 1 0 0 0 0 1 2 0 0 0 1\n", &l).unwrap();
        assert_eq!(p[0].0, 0);
        assert_eq!(p[0].1[11], 2.0);
        assert!(parse_cam_poses("0 1 0 0\n", &l).unwrap_err().to_string().contains("line 1"));
        assert!(parse_cam_poses("x 1 0 0 0 0 1 0 0 0 0 1 2 0 0 0 1\n", &l).is_err());
    }
}
