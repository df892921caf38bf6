//! BlendedMVS, BlendedMVS+ and BlendedMVS++ (low-res release; datasets.md §1.3).
//!
//! ```text
//! <root>/<PID>/blended_images/{id:08}.jpg          colour (the `_masked.jpg` twins are ignored)
//! <root>/<PID>/cams/{id:08}_cam.txt                MVSNet camera: world-to-camera 4x4, K, depth line
//! <root>/<PID>/cams/pair.txt                       source views per reference view ([`read_pair_txt`])
//! <root>/<PID>/rendered_depth_maps/{id:08}.pfm     `Pf` f32 z-depth, 0 = empty mesh
//! ```
//!
//! Scene directories are found directly under `<root>` (DUSt3R unzips the three releases into
//! one folder) or one level down, e.g. `<root>/BlendedMVS++/<PID>` (scene id
//! `BlendedMVS++/<PID>`). Frames are the `*_cam.txt` files, in id order. The depth line's
//! `DEPTH_MIN` / `DEPTH_MAX` may be <= 0 for some cameras (README); it is not used.
//! K is taken as pixel-centre (as DUSt3R does), poses are the inverse of the stored
//! extrinsic (`geloc_core::convert::mvsnet`). PFM rows are bottom-up and the byte order
//! follows the scale's sign (`formats::pfm`). Model units: not metric.
//!
//! DUSt3R's preprocessed layout (`preprocess_blendedMVS.py` output) is read too: a scene
//! directory without `cams/` holding `{id:08}.jpg`, `{id:08}.exr` (f32 depth) and
//! `{id:08}.npz` with `intrinsics` (3x3, pixel-centre, already rescaled to the stored image)
//! and the camera-to-world `R_cam2world` (3x3) / `t_cam2world` (3).
//!
//! Split (DUSt3R's `blendedmvs.py`): `seq_low` = the last 16 hex digits of the PID;
//! validation iff `seq_low % 10 == 0` ([`is_validation`]).

use std::path::{Path, PathBuf};

use geloc_core::convert::mvsnet::from_numbers;

use super::common::{
    depth_f32, found_scenes, has_extension, load_rgb_complete, npz_f64s, open_npz, require_dir,
    scene_ref, send_frames, stems_with_suffix, subdirs, Fault,
};
use crate::adapter::{Adapter, AdapterError, DepthSource, RawView, SceneRef, Sink};
use crate::error::{ErrorKind, Format, FormatError};
use crate::formats::cam_txt::read_cam_txt;
use crate::formats::exr::read_exr_depth;
use crate::formats::pfm::read_pfm;
use crate::limits::{read_text, Limits};

const NAME: &str = "blendedmvs";

/// The BlendedMVS adapter.
#[derive(Debug, Clone, Copy, Default)]
pub struct BlendedMvs;

/// One entry of `pair.txt`: a reference view and its (source view, score) list.
#[derive(Debug, Clone, PartialEq)]
pub struct PairEntry {
    /// Reference view id.
    pub reference: u32,
    /// Source views with their scores, as listed (best first).
    pub sources: Vec<(u32, f64)>,
}

/// Whether a BlendedMVS scene id (24 hex digits, possibly after a `variant/` prefix) is in
/// DUSt3R's validation split (`seq_low % 10 == 0`); `None` if the id is not 24 hex digits.
pub fn is_validation(scene: &str) -> Option<bool> {
    let pid = scene.rsplit('/').next().unwrap_or(scene);
    if pid.len() != 24 || !pid.bytes().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    u64::from_str_radix(pid.get(8..)?, 16).ok().map(|low| low % 10 == 0)
}

/// Parses `pair.txt`: the view count, then per reference view its id line and a line
/// `n id0 score0 id1 score1 ...` (n may be below 10).
pub fn parse_pair_txt(text: &str, limits: &Limits) -> Result<Vec<PairEntry>, ErrorKind> {
    let mut lines =
        text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|l| !l.1.is_empty());
    let (ln, first) = lines.next().ok_or_else(|| ErrorKind::Invalid("empty pair.txt".into()))?;
    let total: u64 =
        first.parse().map_err(|_| ErrorKind::line(ln, format!("view count {first:?}")))?;
    limits.check_items("pair.txt views", total)?;
    let mut out = Vec::new();
    for _ in 0..total {
        let (ln, l) = lines.next().ok_or_else(|| {
            ErrorKind::Invalid(format!("pair.txt declares {total} views, has {}", out.len()))
        })?;
        let reference: u32 =
            l.parse().map_err(|_| ErrorKind::line(ln, format!("reference id {l:?}")))?;
        let (ln, l) = lines
            .next()
            .ok_or_else(|| ErrorKind::line(ln, "reference view without a source line"))?;
        let toks: Vec<&str> = l.split_ascii_whitespace().collect();
        let n: usize = toks
            .first()
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| ErrorKind::line(ln, "missing source count"))?;
        if toks.len() != 1 + 2 * n {
            return Err(ErrorKind::line(
                ln,
                format!("{n} sources need {} numbers, found {}", 2 * n, toks.len() - 1),
            ));
        }
        let mut sources = Vec::with_capacity(n);
        for p in toks[1..].chunks_exact(2) {
            let id: u32 =
                p[0].parse().map_err(|_| ErrorKind::line(ln, format!("id {:?}", p[0])))?;
            let s: f64 =
                p[1].parse().map_err(|_| ErrorKind::line(ln, format!("score {:?}", p[1])))?;
            if !s.is_finite() {
                return Err(ErrorKind::line(ln, format!("score {s} is not finite")));
            }
            sources.push((id, s));
        }
        out.push(PairEntry { reference, sources });
    }
    Ok(out)
}

/// Reads `cams/pair.txt` (errors name the file).
pub fn read_pair_txt(path: &Path, limits: &Limits) -> Result<Vec<PairEntry>, FormatError> {
    let text = read_text(path, Format::Text, limits)?;
    parse_pair_txt(&text, limits).map_err(|k| FormatError::new(path, Format::Text, k))
}

fn is_scene(dir: &Path) -> bool {
    (dir.join("cams").is_dir() && dir.join("blended_images").is_dir()) || is_processed(dir)
}

/// A DUSt3R-processed scene: `{id}.npz` files directly in the directory.
fn is_processed(dir: &Path) -> bool {
    !dir.join("cams").exists() && has_extension(dir, "npz")
}

impl Adapter for BlendedMvs {
    fn name(&self) -> &'static str {
        NAME
    }

    fn description(&self) -> &'static str {
        "BlendedMVS / BlendedMVS+ / BlendedMVS++: blended_images, PFM depth, MVSNet cams (not metric)"
    }

    fn metric(&self) -> bool {
        false
    }

    fn has_depth(&self) -> bool {
        true
    }

    fn list_scenes(&self, root: &Path, _limits: &Limits) -> Result<Vec<SceneRef>, AdapterError> {
        require_dir(NAME, root)?;
        let mut scenes = Vec::new();
        for (name, dir) in subdirs(root)? {
            if is_scene(&dir) {
                scenes.push(scene_ref(NAME, root, name));
            } else {
                for (sub, sdir) in subdirs(&dir)? {
                    if is_scene(&sdir) {
                        scenes.push(scene_ref(NAME, root, format!("{name}/{sub}")));
                    }
                }
            }
        }
        found_scenes(NAME, root, scenes, "no <PID>/{cams,blended_images} scene directories")
    }

    fn read_scene(
        &self,
        scene: &SceneRef,
        limits: &Limits,
        sink: &mut Sink<'_>,
    ) -> Result<(), AdapterError> {
        let dir = scene.root.join(&scene.name);
        if is_processed(&dir) {
            return read_processed(scene, &dir, limits, sink);
        }
        let cams = dir.join("cams");
        if !cams.is_dir() {
            return Err(AdapterError::Missing { path: cams, what: "BlendedMVS cams folder" });
        }
        let ids = stems_with_suffix(&cams, "_cam.txt")?;
        if ids.is_empty() {
            return Err(AdapterError::Missing {
                path: cams.join("{id:08}_cam.txt"),
                what: "BlendedMVS camera files",
            });
        }
        let frames = ids.into_iter().map(|id| (id, ()));
        send_frames(&scene.name, frames, sink, |id, ()| view(scene, &dir, id, limits));
        Ok(())
    }
}

fn read_processed(
    scene: &SceneRef,
    dir: &Path,
    limits: &Limits,
    sink: &mut Sink<'_>,
) -> Result<(), AdapterError> {
    let frames = stems_with_suffix(dir, ".npz")?.into_iter().map(|id| (id, ()));
    send_frames(&scene.name, frames, sink, |id, ()| processed_view(scene, dir, id, limits));
    Ok(())
}

fn processed_view(
    scene: &SceneRef,
    dir: &Path,
    id: &str,
    limits: &Limits,
) -> Result<RawView, Fault> {
    let npz_path = dir.join(format!("{id}.npz"));
    let mut z = open_npz(&npz_path, limits)?;
    let k = npz_f64s::<9>(&mut z, "intrinsics", &npz_path)?;
    let r = npz_f64s::<9>(&mut z, "R_cam2world", &npz_path)?;
    let t = npz_f64s::<3>(&mut z, "t_cam2world", &npz_path)?;
    let bad = |e: geloc_core::CoreError| {
        Fault::new(&npz_path, "invalid_camera", format!("{}: {e}", npz_path.display()))
    };
    let k =
        geloc_core::Intrinsics::from_matrix(&nalgebra::Matrix3::from_row_slice(&k)).map_err(bad)?;
    let pose = geloc_core::convert::extrinsics::world_from_cam(
        geloc_core::convert::extrinsics::PoseDirection::CamToWorld,
        &nalgebra::Matrix3::from_row_slice(&r),
        &nalgebra::Vector3::new(t[0], t[1], t[2]),
    )
    .map_err(bad)?;
    let img_path = dir.join(format!("{id}.jpg"));
    let (rgb, w, h) = load_rgb_complete(&img_path, limits)?;
    let depth_path = dir.join(format!("{id}.exr"));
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
        metric: false,
        has_depth: true,
        source: img_path,
    })
}

fn view(scene: &SceneRef, dir: &Path, id: &str, limits: &Limits) -> Result<RawView, Fault> {
    let cam_path = dir.join(format!("cams/{id}_cam.txt"));
    let cam =
        read_cam_txt(&cam_path, limits).map_err(|e| Fault::new(&cam_path, "bad_camera", e))?;
    let mut ext = [0.0; 16];
    for (i, v) in cam.extrinsic.iter().flatten().enumerate() {
        ext[i] = *v;
    }
    let mut int = [0.0; 9];
    for (i, v) in cam.intrinsic.iter().flatten().enumerate() {
        int[i] = *v;
    }
    let (pose, k) = from_numbers(&ext, &int).map_err(|e| {
        Fault::new(&cam_path, "invalid_camera", format!("{}: {e}", cam_path.display()))
    })?;
    let img_path = dir.join(format!("blended_images/{id}.jpg"));
    let (rgb, w, h) = load_rgb_complete(&img_path, limits)?;
    let depth_path: PathBuf = dir.join(format!("rendered_depth_maps/{id}.pfm"));
    if !depth_path.is_file() {
        return Err(Fault::new(&depth_path, "missing_depth", "depth map not found"));
    }
    let pfm = read_pfm(&depth_path, limits).map_err(|e| Fault::new(&depth_path, "bad_depth", e))?;
    if pfm.channels != 1 {
        return Err(Fault::new(
            &depth_path,
            "bad_depth",
            format!(
                "{}: colour PFM (PF) where a depth map (Pf) was expected",
                depth_path.display()
            ),
        ));
    }
    let (depth, _) = depth_f32(&depth_path, (pfm.width, pfm.height), (w, h), pfm.data)?;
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
        metric: false,
        has_depth: true,
        source: img_path,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_txt_and_split() {
        let l = Limits::default();
        let p = parse_pair_txt("2\n0\n2 1 310.5 7 20\n1\n1 0 310.5\n", &l).unwrap();
        assert_eq!(p[0], PairEntry { reference: 0, sources: vec![(1, 310.5), (7, 20.0)] });
        assert_eq!(p[1].sources, vec![(0, 310.5)]);
        assert!(parse_pair_txt("3\n0\n1 1 2.0\n", &l).is_err());
        assert!(parse_pair_txt("1\n0\n2 1 2.0\n", &l).unwrap_err().to_string().contains("line 3"));
        assert!(parse_pair_txt("1\n0\n1 1 nan\n", &l).is_err());
        assert_eq!(is_validation("5a0b00000000000000000000"), Some(true));
        assert_eq!(is_validation("BlendedMVS+/5a0b000000000000000003ef"), Some(false));
        assert_eq!(is_validation("5a0b00000000000000000014"), Some(true)); // 0x14 = 20
        assert_eq!(is_validation("not-a-pid"), None);
    }
}
