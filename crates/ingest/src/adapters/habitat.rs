//! Habitat as rendered by DUSt3R's `preprocess_habitat.py` (datasets.md §1.2).
//!
//! ```text
//! <root>/<relpath>/{batch}_{view}.jpeg                 RGB (views 1..5 of a batch)
//! <root>/<relpath>/{batch}_{view}_depth.exr            half-float z-depth, 0 = invalid
//! <root>/<relpath>/{batch}_{view}_camera_params.json   camera_intrinsics, size, R/t_cam2world
//! <root>/Habitat_all_scenes.txt, Habitat_{n}_scenes_{train,val}.txt   "relpath/batch" lists
//! ```
//!
//! A scene is a directory (up to 4 levels below the root) holding `*_camera_params.json`;
//! its id is the relative path. Frames are `{batch}_{view}`, sorted. The intrinsics are used
//! as stored: the renderer already applied the colmap-to-OpenCV -0.5 shift, so they are in
//! geloc's pixel-centre convention. Poses are camera-to-world with OpenCV camera axes; the
//! world is Habitat's (y up) and is not changed. Metres (metric).
//!
//! Non-finite poses occur (DUSt3R's loader steps to the next view when it meets one). Python's
//! `json.dump` writes them as the bare tokens `NaN` / `Infinity`, which strict JSON refuses;
//! they are read here and such a view becomes a `non_finite_pose` [`crate::adapter::Skip`],
//! counted by the caller like every skip. [`read_scene_list`] reads the scene lists.

use std::path::Path;

use geloc_core::convert::extrinsics::{world_from_cam, PoseDirection};
use geloc_core::Intrinsics;
use nalgebra::{Matrix3, Vector3};

use super::common::{
    depth_f32, entries, found_scenes, load_rgb_complete, require_dir, scene_ref, send_frames,
    stems_with_suffix, subdirs, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::error::{ErrorKind, Format, FormatError};
use crate::formats::exr::read_exr_depth;
use crate::limits::{read_text, Limits};

const NAME: &str = "habitat";
const CAM_SUFFIX: &str = "_camera_params.json";
const MAX_DEPTH: usize = 4;

/// The Habitat adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct Habitat;

/// Replaces Python's non-standard JSON tokens `NaN`, `Infinity`, `-Infinity` (outside
/// strings) by `null`.
pub fn python_json_to_strict(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let (mut in_str, mut escaped) = (false, false);
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_str {
            out.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_str = false;
            }
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_str = true;
        }
        let token = ["-Infinity", "Infinity", "NaN"].into_iter().find(|t| rest.starts_with(t));
        if let Some(t) = token {
            out.push_str("null");
            rest = &rest[t.len()..];
        } else {
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    out
}

/// The camera file of one view.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraParams {
    /// `camera_intrinsics`, row-major (`NaN` where the file had a non-finite value).
    pub k: [[f64; 3]; 3],
    /// `size` = `[W, H]`.
    pub size: [u32; 2],
    /// `R_cam2world`, row-major (`NaN` for non-finite values).
    pub r: [[f64; 3]; 3],
    /// `t_cam2world` (`NaN` for non-finite values).
    pub t: [f64; 3],
}

fn numbers(v: &serde_json::Value, key: &str, n: usize) -> Result<Vec<f64>, ErrorKind> {
    let flat: Vec<&serde_json::Value> = match v.get(key) {
        Some(serde_json::Value::Array(a)) => {
            if a.iter().all(|x| x.is_array()) {
                a.iter().filter_map(|x| x.as_array()).flatten().collect()
            } else {
                a.iter().collect()
            }
        }
        _ => return Err(ErrorKind::Invalid(format!("missing array {key:?}"))),
    };
    if flat.len() != n {
        return Err(ErrorKind::Invalid(format!(
            "{key:?} has {} numbers, expected {n}",
            flat.len()
        )));
    }
    flat.iter()
        .map(|x| match x {
            serde_json::Value::Null => Ok(f64::NAN),
            x => x
                .as_f64()
                .ok_or_else(|| ErrorKind::Invalid(format!("{key:?}: {x} is not a number"))),
        })
        .collect()
}

/// Parses a `_camera_params.json`.
pub fn parse_camera_params(text: &str) -> Result<CameraParams, ErrorKind> {
    let v: serde_json::Value = serde_json::from_str(&python_json_to_strict(text))
        .map_err(|e| ErrorKind::decode("JSON", e))?;
    let k = numbers(&v, "camera_intrinsics", 9)?;
    let r = numbers(&v, "R_cam2world", 9)?;
    let t = numbers(&v, "t_cam2world", 3)?;
    let size = numbers(&v, "size", 2)?;
    let dim = |x: f64| {
        (x.fract() == 0.0 && (1.0..=f64::from(u32::MAX)).contains(&x))
            .then_some(x as u32)
            .ok_or_else(|| ErrorKind::Invalid(format!("size value {x} is not a positive integer")))
    };
    let m3 = |v: &[f64]| [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]];
    Ok(CameraParams {
        k: m3(&k),
        size: [dim(size[0])?, dim(size[1])?],
        r: m3(&r),
        t: [t[0], t[1], t[2]],
    })
}

/// Reads a `_camera_params.json` (errors name the file).
pub fn read_camera_params(path: &Path, limits: &Limits) -> Result<CameraParams, FormatError> {
    let small = Limits { max_file_bytes: limits.max_file_bytes.min(1 << 20), ..*limits };
    let text = read_text(path, Format::Json, &small)?;
    parse_camera_params(&text).map_err(|k| FormatError::new(path, Format::Json, k))
}

/// Reads a scene list (`Habitat_all_scenes.txt`, `Habitat_{n}_scenes_{split}.txt`): one
/// `relpath/batch` key per line, returned as (scene relpath, batch label), in file order.
pub fn read_scene_list(path: &Path, limits: &Limits) -> Result<Vec<(String, String)>, FormatError> {
    let text = read_text(path, Format::Text, limits)?;
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() {
            continue;
        }
        let (scene, batch) = l.rsplit_once('/').ok_or_else(|| {
            FormatError::new(
                path,
                Format::Text,
                ErrorKind::line(i + 1, format!("{l:?} is not relpath/batch")),
            )
        })?;
        out.push((scene.to_owned(), batch.to_owned()));
    }
    Ok(out)
}

fn has_cameras(dir: &Path) -> Result<bool, AdapterError> {
    Ok(entries(dir)?
        .iter()
        .any(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.ends_with(CAM_SUFFIX))))
}

fn walk(dir: &Path, rel: &str, depth: usize, out: &mut Vec<String>) -> Result<(), AdapterError> {
    if !rel.is_empty() && has_cameras(dir)? {
        out.push(rel.to_owned());
    }
    if depth < MAX_DEPTH {
        for (name, sub) in subdirs(dir)? {
            let r = if rel.is_empty() { name } else { format!("{rel}/{name}") };
            walk(&sub, &r, depth + 1, out)?;
        }
    }
    Ok(())
}

impl Adapter for Habitat {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "Habitat (DUSt3R renderer): {batch}_{view}.jpeg, half-float depth EXR, camera-to-world JSON (metric)"
    }

    fn metric(&self) -> bool {
        true
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let mut names = Vec::new();
        walk(root, "", 0, &mut names)?;
        let scenes = names.into_iter().map(|name| scene_ref(NAME, root, name)).collect();
        found_scenes(NAME, root, scenes, format!("no directory with *{CAM_SUFFIX} files"))
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let dir = scene.root.join(&scene.name);
        if !dir.is_dir() {
            return Err(AdapterError::Missing { path: dir, what: "Habitat scene directory" });
        }
        let frames = stems_with_suffix(&dir, CAM_SUFFIX)?.into_iter().map(|id| (id, ()));
        send_frames(&scene.name, frames, sink, |id, ()| view(scene, &dir, id, limits));
        Ok(())
    }
}

fn view(scene: &SceneRef, dir: &Path, id: &str, limits: &Limits) -> Result<RawView, Fault> {
    let cam_path = dir.join(format!("{id}{CAM_SUFFIX}"));
    let cam = read_camera_params(&cam_path, limits)
        .map_err(|e| Fault::new(&cam_path, "bad_camera", e))?;
    let finite = cam.r.iter().flatten().chain(&cam.t).all(|v| v.is_finite());
    if !finite {
        return Err(Fault::new(
            &cam_path,
            "non_finite_pose",
            format!("{}: R_cam2world / t_cam2world not finite", cam_path.display()),
        ));
    }
    let bad = |e: geloc_core::CoreError| {
        Fault::new(&cam_path, "invalid_camera", format!("{}: {e}", cam_path.display()))
    };
    let r = Matrix3::from_fn(|i, j| cam.r[i][j]);
    let pose = world_from_cam(PoseDirection::CamToWorld, &r, &Vector3::from(cam.t)).map_err(bad)?;
    let k = Intrinsics::from_matrix(&Matrix3::from_fn(|i, j| cam.k[i][j])).map_err(bad)?;
    let img_path = dir.join(format!("{id}.jpeg"));
    let (rgb, w, h) = load_rgb_complete(&img_path, limits)?;
    if cam.size != [w, h] {
        return Err(Fault::new(
            &cam_path,
            "size_mismatch",
            format!("{}: size {:?} but the image is {w}x{h}", cam_path.display(), cam.size),
        ));
    }
    let depth_path = dir.join(format!("{id}_depth.exr"));
    if !depth_path.is_file() {
        return Err(Fault::new(&depth_path, "missing_depth", "depth EXR not found"));
    }
    let exr =
        read_exr_depth(&depth_path, limits).map_err(|e| Fault::new(&depth_path, "bad_depth", e))?;
    let (depth, _) = depth_f32(&depth_path, (exr.width, exr.height), (w, h), exr.data)?;
    Ok(RawView {
        dataset: NAME,
        scene: scene.name.clone(),
        frame_id: id.to_owned(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn python_tokens_and_params() {
        assert_eq!(
            python_json_to_strict(r#"{"a": [NaN, -Infinity, Infinity], "NaN": "x\"NaN"}"#),
            r#"{"a": [null, null, null], "NaN": "x\"NaN"}"#
        );
        let j = r#"{"camera_intrinsics": [[100.0, 0.0, 63.5], [0.0, 100.0, 63.5], [0.0, 0.0, 1.0]],
            "size": [128, 128], "R_cam2world": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
            "t_cam2world": [NaN, 2.0, 3.0]}"#;
        let c = parse_camera_params(j).unwrap();
        assert!(c.t[0].is_nan() && c.t[1] == 2.0 && c.size == [128, 128]);
        assert!(parse_camera_params(&j.replace("\"size\": [128, 128]", "\"size\": [128.5, 1]"))
            .is_err());
        assert!(parse_camera_params(&j.replace(", 3.0]", "]")).is_err());
        assert!(parse_camera_params("{").is_err());
    }
}
