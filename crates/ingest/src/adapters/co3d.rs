//! CO3Dv2 raw release: `<root>/<category>/frame_annotations.jgz` + per-sequence images,
//! float16-bit-pattern depth PNGs and depth masks (datasets.md §1.1).
//!
//! Scenes are `<category>/<sequence_name>` (sequences from `sequence_annotations.jgz`, or
//! from the frame annotations when that file is absent); frames are ordered by
//! `frame_number` and their id is the zero-padded `frame_number` (not the file-name suffix,
//! which differs in general). Per frame: the image at `image.path` (relative to the root),
//! whose size must equal `image.size = [H, W]`; pose from PyTorch3D `R, T` and intrinsics
//! from NDC honouring the frame's own `intrinsics_format` (both through
//! `geloc_core::convert::pytorch3d`, which also fixes DUSt3R's missing −0.5 px); depth
//! `f16(sample) * scale_adjustment` with non-finite/negative values zeroed, then pixels whose
//! `depth_masks/*.png` value is 0 zeroed (as PyTorch3D's loader does). Not metric.
//! Set lists (`set_lists/set_lists_*.json`) are read by [`read_set_lists`] for split
//! selection by the manifest layer; the adapter itself delivers every annotated frame.
//! A category's `frame_annotations.jgz` (every sequence of the category) is parsed once and
//! kept for its other sequences while its bytes are unchanged (`sequence_frames`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use geloc_core::convert::pytorch3d::{intrinsics_from_ndc, world_from_cam, NdcFormat};
use geloc_core::DepthMap;
use nalgebra::{Matrix3, Vector3};

use super::common::{
    apply_mask, entries, found_scenes, load_rgb, require_dir, scene_ref, send_frames, subdirs,
    Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::error::{ErrorKind, Format, FormatError};
use crate::formats::jgz::{
    parse_frame_annotations, read_frame_annotations, read_sequence_annotations, FrameAnnotation,
};
use crate::formats::png16::read_png16;
use crate::limits::{read_file, read_text, Limits};

/// The CO3Dv2 adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct Co3d;

const NAME: &str = "co3d";
const FRAME_ANNOTATIONS: &str = "frame_annotations.jgz";
const SEQUENCE_ANNOTATIONS: &str = "sequence_annotations.jgz";

/// Split of each `(sequence_name, frame_number)` listed in the category's set-list files
/// (`set_lists/set_lists_<subset>.json`, `{"train"|"val"|"test": [[seq, frame, path], ...]}`),
/// keyed by subset file stem (e.g. `set_lists_fewview_train`). Sorted maps throughout.
pub type SetLists = BTreeMap<String, BTreeMap<(String, i64), String>>;

/// Reads every set-list file of a category directory.
pub fn read_set_lists(category_dir: &Path, limits: &Limits) -> Result<SetLists, AdapterError> {
    let dir = category_dir.join("set_lists");
    let mut out = SetLists::new();
    if !dir.is_dir() {
        return Ok(out);
    }
    for p in entries(&dir)? {
        let Some(stem) = p.file_stem().and_then(|s| s.to_str()) else { continue };
        if p.extension().is_none_or(|e| e != "json") {
            continue;
        }
        let text = read_text(&p, Format::Jgz, limits)?;
        let bad = |m: String| FormatError::new(&p, Format::Jgz, ErrorKind::Invalid(m));
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| FormatError::new(&p, Format::Jgz, ErrorKind::decode("JSON", e)))?;
        let obj = v.as_object().ok_or_else(|| bad("set list is not a JSON object".into()))?;
        let mut m = BTreeMap::new();
        for (split, entries) in obj {
            let list = entries.as_array().ok_or_else(|| bad(format!("{split:?} is not a list")))?;
            for e in list {
                let (Some(seq), Some(frame)) =
                    (e.get(0).and_then(|s| s.as_str()), e.get(1).and_then(|f| f.as_i64()))
                else {
                    return Err(
                        bad(format!("{split:?} entry {e} is not [seq, frame, path]")).into()
                    );
                };
                m.insert((seq.to_owned(), frame), split.clone());
            }
        }
        out.insert(stem.to_owned(), m);
    }
    Ok(out)
}

impl Adapter for Co3d {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "CO3Dv2 raw release (frame_annotations.jgz, f16-bit depth PNGs, depth masks; not metric)"
    }

    fn metric(&self) -> bool {
        false
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let mut scenes = Vec::new();
        for (cat, dir) in subdirs(root)? {
            let fa = dir.join(FRAME_ANNOTATIONS);
            if !fa.is_file() {
                continue;
            }
            let sa = dir.join(SEQUENCE_ANNOTATIONS);
            let mut seqs: Vec<String> = if sa.is_file() {
                read_sequence_annotations(&sa, limits)?
                    .into_iter()
                    .map(|s| s.sequence_name)
                    .collect()
            } else {
                read_frame_annotations(&fa, limits)?.into_iter().map(|f| f.sequence_name).collect()
            };
            seqs.sort();
            seqs.dedup();
            scenes.extend(seqs.into_iter().map(|s| scene_ref(NAME, root, format!("{cat}/{s}"))));
        }
        found_scenes(NAME, root, scenes, format!("no <category>/{FRAME_ANNOTATIONS}"))
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let (cat, seq) = scene.name.split_once('/').ok_or_else(|| AdapterError::Missing {
            path: scene.root.join(&scene.name),
            what: "CO3D scene id of the form <category>/<sequence>",
        })?;
        let fa = scene.root.join(cat).join(FRAME_ANNOTATIONS);
        if !fa.is_file() {
            return Err(AdapterError::Missing { path: fa, what: "CO3D frame annotations" });
        }
        let frames = sequence_frames(&fa, seq, limits)?;
        let ids = frames.iter().map(|fr| (format!("{:06}", fr.frame_number), fr));
        send_frames(&scene.name, ids, sink, |id, fr| frame_view(scene, id, fr, &fa, limits));
        Ok(())
    }
}

/// A category's frame annotations grouped by sequence, each sorted by frame number (stable:
/// file order among equal numbers), with the xxh3 of the `.jgz` bytes they came from.
struct Grouped {
    path: PathBuf,
    xxh3: u64,
    sequences: Arc<BTreeMap<String, Vec<FrameAnnotation>>>,
}

/// Categories kept parsed (scenes are read in sorted order, so the scenes in flight span at
/// most a category boundary).
const CACHED_CATEGORIES: usize = 2;

/// Recently parsed annotation files. An entry is used only for the same path and the same
/// file bytes (xxh3 of the compressed file, read again for every scene), so a rewritten
/// file is parsed again.
static ANNOTATIONS: Mutex<Vec<Grouped>> = Mutex::new(Vec::new());

/// The frames of sequence `seq` in `frame_annotations.jgz` at `fa`, sorted by frame number.
/// A real category file holds every sequence of the category (tens of thousands of frames),
/// so it is parsed once per category, not once per sequence.
fn sequence_frames(
    fa: &Path,
    seq: &str,
    limits: &Limits,
) -> Result<Vec<FrameAnnotation>, AdapterError> {
    let bytes = read_file(fa, Format::Jgz, limits)?;
    let xxh3 = geloc_shard::hash::xxh3_64(&bytes);
    // Held while parsing: a worker that needs the same category waits for the result.
    let mut cache = ANNOTATIONS.lock().unwrap_or_else(|p| p.into_inner());
    let hit = cache.iter().find(|g| g.xxh3 == xxh3 && g.path == fa);
    let sequences = match hit {
        Some(g) => Arc::clone(&g.sequences),
        None => {
            let mut grouped: BTreeMap<String, Vec<FrameAnnotation>> = BTreeMap::new();
            for f in parse_frame_annotations(&bytes, fa, limits)? {
                grouped.entry(f.sequence_name.clone()).or_default().push(f);
            }
            for frames in grouped.values_mut() {
                frames.sort_by_key(|f| f.frame_number);
            }
            let sequences = Arc::new(grouped);
            if cache.len() >= CACHED_CATEGORIES {
                cache.remove(0);
            }
            cache.push(Grouped { path: fa.to_path_buf(), xxh3, sequences: Arc::clone(&sequences) });
            sequences
        }
    };
    drop(cache);
    Ok(sequences.get(seq).cloned().unwrap_or_default())
}

fn frame_view(
    scene: &SceneRef,
    id: &str,
    fr: &FrameAnnotation,
    annotations: &Path,
    limits: &Limits,
) -> Result<RawView, Fault> {
    let img_path = scene.root.join(&fr.image.path);
    let (rgb, w, h) = load_rgb(&img_path, limits)?;
    let [ah, aw] = fr.image.size;
    if (aw, ah) != (w, h) {
        return Err(Fault::new(
            &img_path,
            "size_mismatch",
            format!("image is {w}x{h}, annotation image.size says {aw}x{ah}"),
        ));
    }
    let vp = fr
        .viewpoint
        .as_ref()
        .ok_or_else(|| Fault::new(annotations, "missing_intrinsics", "frame has no viewpoint"))?;
    let k = NdcFormat::parse(&vp.intrinsics_format)
        .and_then(|f| {
            intrinsics_from_ndc(f, vp.focal_length, vp.principal_point, w as usize, h as usize)
        })
        .map_err(|e| Fault::new(annotations, "invalid_intrinsics", e))?;
    let r = Matrix3::from_fn(|i, j| vp.r[i][j]);
    let t = Vector3::new(vp.t[0], vp.t[1], vp.t[2]);
    let pose = world_from_cam(&r, &t).map_err(|e| Fault::new(annotations, "invalid_pose", e))?;
    let depth = match &fr.depth {
        None => None,
        Some(d) => Some(read_depth(&scene.root, d, w, h, limits)?),
    };
    Ok(RawView {
        dataset: NAME,
        scene: scene.name.clone(),
        frame_id: id.to_owned(),
        rgb,
        width: w,
        height: h,
        depth_source: if depth.is_some() { DepthSource::Dataset } else { DepthSource::None },
        depth,
        intrinsics: k,
        world_from_cam: pose,
        metric: false,
        has_depth: true,
        source: img_path,
    })
}

fn read_depth(
    root: &Path,
    d: &crate::formats::jgz::DepthAnnotation,
    w: u32,
    h: u32,
    limits: &Limits,
) -> Result<DepthMap, Fault> {
    let path: PathBuf = root.join(&d.path);
    if !path.is_file() {
        return Err(Fault::new(&path, "missing_depth", "depth PNG not found"));
    }
    let png = read_png16(&path, limits).map_err(|e| Fault::new(&path, "bad_depth", e))?;
    if (png.width, png.height) != (w, h) {
        return Err(Fault::new(
            &path,
            "depth_size_mismatch",
            format!("depth is {}x{}, image is {w}x{h}", png.width, png.height),
        ));
    }
    let (mut depth, _sanitized) =
        DepthMap::from_f16_bits(w as usize, h as usize, &png.data, d.scale_adjustment)
            .map_err(|e| Fault::new(&path, "bad_depth", e))?;
    if let Some(mp) = &d.mask_path {
        let keep = |m: u8| m != 0;
        apply_mask(&mut depth, &root.join(mp), (w, h), "depth_size_mismatch", keep, limits)?;
    }
    Ok(depth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn write_jgz(path: &Path, frames: &[(&str, i64)]) {
        let list: Vec<serde_json::Value> = frames
            .iter()
            .map(|(seq, n)| {
                serde_json::json!({"sequence_name": seq, "frame_number": n,
                    "frame_timestamp": 0.0, "image": {"path": format!("{seq}/{n}.jpg"),
                    "size": [4, 4]}})
            })
            .collect();
        let mut z = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        z.write_all(serde_json::to_string(&list).unwrap().as_bytes()).unwrap();
        std::fs::write(path, z.finish().unwrap()).unwrap();
    }

    fn numbers(fa: &Path, seq: &str) -> Vec<(String, i64)> {
        let l = Limits::default();
        let v = sequence_frames(fa, seq, &l).unwrap();
        v.into_iter().map(|f| (f.image.path, f.frame_number)).collect()
    }

    #[test]
    fn sequence_frames_are_sorted_and_follow_a_rewritten_file() {
        let dir = tempfile::tempdir().unwrap();
        let fa = dir.path().join(FRAME_ANNOTATIONS);
        write_jgz(&fa, &[("b", 2), ("a", 7), ("b", 0), ("a", 3), ("b", 1)]);
        let b = vec![("b/0.jpg".into(), 0), ("b/1.jpg".into(), 1), ("b/2.jpg".into(), 2)];
        assert_eq!(numbers(&fa, "b"), b);
        assert_eq!(numbers(&fa, "a"), vec![("a/3.jpg".into(), 3), ("a/7.jpg".into(), 7)]);
        assert!(numbers(&fa, "c").is_empty());
        // Same path, new content (same length and possibly the same mtime): parsed again.
        write_jgz(&fa, &[("b", 5), ("a", 7), ("b", 0), ("a", 3), ("b", 1)]);
        assert_eq!(numbers(&fa, "b")[2], ("b/5.jpg".into(), 5));
        std::fs::write(&fa, b"\x1f\x8bnot gzip").unwrap();
        let e = sequence_frames(&fa, "b", &Limits::default()).unwrap_err().to_string();
        assert!(e.contains(FRAME_ANNOTATIONS), "{e}");
    }
}
