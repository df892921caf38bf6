//! Import of DUSt3R-family pair files (datasets.md §2.2, §3.2, §4.2, §5.3, §1.1, §1.3, §1.4),
//! read with geloc-ingest's bounded npy / npz readers, and resolution to view ids.
//!
//! Each file gives upstream references (scene, image name); [`read_pair_file`] decodes them
//! as stored, [`resolve_pairs`] maps them to view ids with a [`ViewResolver`] (the view
//! store, or a [`MapResolver`]) and counts and lists what does not resolve (for example
//! ScanNet++ frames removed upstream, reloc3r #16).
//!
//! | [`PairFileKind`] | file | references |
//! |---|---|---|
//! | `SelectedPairs` | ScanNet++ / ARKitScenes `<scene>/selected_pairs.npz`: `selection` (names), `pairs` (N x k indices, columns 0-1) | (the scene given, `selection[i]`) |
//! | `AllMetadata` | ScanNet++ / ARKitScenes `all_metadata.npz`: `scenes`, `sceneids` (per image), `images`, `pairs` (N x k global image indices, columns 0-1) | (`scenes[sceneids[i]]`, `images[i]`) |
//! | `MegaDepth` | `megadepth_pairs.npz` (= `all_metadata.npz`): `scenes` (`"<scene> <k>"`), `images`, `pairs` structured (`scene_id`, `im1_id`, `im2_id`, `score`) | (`scenes[scene_id]`, `images[im]`), score kept |
//! | `BlendedMvs` | `blendedmvs_pairs.npy` structured, fields in order (seq_high, seq_low, img1, img2, score) | (`{seq_high:08x}{seq_low:016x}`, `{img:08}`), score kept |
//! | `StaticThings3D` | `staticthings_pairs.npy` structured, fields in order (scene, seq, cam1, im1, cam2, im2) | (`TRAIN/{scene}/{seq:04}`, `{left or right}/{im:04}`) |
//! | `Waymo` | `waymo_pairs.npz`: `scenes`, `frames`, `pairs` (N x 3: scene, frame 1, frame 2) | (`scenes[s]`, `frames[f]`) |
//! | `RealEstate10K` | ReLoc3R `{split}_metadata_pairs.npz`: `img_pairs` (N x 2 relative image paths) | (path up to the last `/`, file name) |
//!
//! Object (pickled) arrays are not read; ReLoc3R's RealEstate10K file loads with
//! `allow_pickle=True` and must hold `img_pairs` as a fixed-width string array here.

use std::collections::BTreeMap;
use std::path::Path;

use geloc_ingest::formats::npy::{read_npy, Dtype, NpyArray};
use geloc_ingest::formats::npz::Npz;
use geloc_ingest::Limits;

use crate::table::PairRow;
use crate::PairsError;

/// Which upstream layout a pair file has (see the module table).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PairFileKind {
    /// `selected_pairs.npz` of one scene.
    SelectedPairs {
        /// The scene the file belongs to (its directory name).
        scene: String,
    },
    /// `all_metadata.npz`.
    AllMetadata,
    /// `megadepth_pairs.npz`.
    MegaDepth,
    /// `blendedmvs_pairs.npy`.
    BlendedMvs,
    /// `staticthings_pairs.npy`.
    StaticThings3D,
    /// `waymo_pairs.npz`.
    Waymo,
    /// ReLoc3R `*_metadata_pairs.npz`.
    RealEstate10K,
}

/// A view as the upstream file names it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct UpstreamRef {
    /// Scene (as the upstream file spells it).
    pub scene: String,
    /// Image name within the scene.
    pub name: String,
}

/// One pair of an upstream file.
#[derive(Debug, Clone, PartialEq)]
pub struct UpstreamPair {
    /// Row in the file.
    pub row: usize,
    /// First view.
    pub a: UpstreamRef,
    /// Second view.
    pub b: UpstreamRef,
    /// The file's score column (NaN when it has none).
    pub score: f64,
}

/// A resolved view: its id and the buckets it serves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResolvedView {
    /// View id in the store.
    pub id: String,
    /// Scene name in the store.
    pub scene: String,
    /// Bucket mask (see [`crate::plan::bucket_bit`]).
    pub buckets: u8,
}

/// Maps upstream references to store views.
pub trait ViewResolver {
    /// The store view an upstream reference names, if any.
    fn resolve(&self, r: &UpstreamRef) -> Option<ResolvedView>;
}

/// A resolver backed by a sorted map.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MapResolver(pub BTreeMap<UpstreamRef, ResolvedView>);

impl ViewResolver for MapResolver {
    fn resolve(&self, r: &UpstreamRef) -> Option<ResolvedView> {
        self.0.get(r).cloned()
    }
}

/// Outcome of [`resolve_pairs`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImportReport {
    /// Pairs in the file.
    pub total: usize,
    /// Pairs whose two views resolved.
    pub resolved: usize,
    /// Pairs with at least one unresolved view.
    pub unresolved_pairs: usize,
    /// Distinct unresolved references, sorted.
    pub unresolved_refs: Vec<UpstreamRef>,
}

fn import_err(path: &Path, reason: impl std::fmt::Display) -> PairsError {
    PairsError::Import { path: path.to_path_buf(), reason: reason.to_string() }
}

fn strings(path: &Path, a: &NpyArray, key: &str) -> Result<Vec<String>, PairsError> {
    a.to_strings().map_err(|e| import_err(path, format!("{key}: {e}")))
}

/// Integer matrix `N x k` (k >= `min_cols`), returned row-major with its k.
fn int_rows(
    path: &Path,
    a: &NpyArray,
    key: &str,
    min_cols: usize,
) -> Result<(Vec<i64>, usize), PairsError> {
    let cols = match a.shape.as_slice() {
        [_, k] if *k >= min_cols => *k,
        [0] => min_cols,
        s => {
            return Err(import_err(
                path,
                format!("{key}: shape {s:?}, expected (N, >= {min_cols})"),
            ))
        }
    };
    Ok((a.to_i64().map_err(|e| import_err(path, format!("{key}: {e}")))?, cols))
}

fn get<'a>(
    path: &Path,
    list: &'a [String],
    i: i64,
    what: &str,
    row: usize,
) -> Result<&'a str, PairsError> {
    usize::try_from(i).ok().and_then(|i| list.get(i)).map(String::as_str).ok_or_else(|| {
        import_err(path, format!("pair row {row}: {what} index {i} outside 0..{}", list.len()))
    })
}

fn structured_fields(path: &Path, a: &NpyArray, expect: usize) -> Result<Vec<String>, PairsError> {
    match &a.dtype {
        Dtype::Structured(f) if f.len() >= expect => Ok(f.iter().map(|f| f.name.clone()).collect()),
        d => Err(import_err(
            path,
            format!("expected a structured array with {expect} fields, found {d:?}"),
        )),
    }
}

/// Decode the pairs of an upstream file (references as stored; see the module table).
pub fn read_pair_file(
    path: &Path,
    kind: &PairFileKind,
    limits: &Limits,
) -> Result<Vec<UpstreamPair>, PairsError> {
    let ie = |k: &str, e: geloc_ingest::ErrorKind| import_err(path, format!("{k}: {e}"));
    let mut out = Vec::new();
    let pair = |row, sa: &str, na: &str, sb: &str, nb: &str, score| UpstreamPair {
        row,
        a: UpstreamRef { scene: sa.to_string(), name: na.to_string() },
        b: UpstreamRef { scene: sb.to_string(), name: nb.to_string() },
        score,
    };
    match kind {
        PairFileKind::SelectedPairs { scene } => {
            let mut z = Npz::open(path, limits)?;
            let sel = strings(path, &z.array("selection")?, "selection")?;
            let (p, k) = int_rows(path, &z.array("pairs")?, "pairs", 2)?;
            for (row, r) in p.chunks_exact(k).enumerate() {
                let (a, b) = (
                    get(path, &sel, r[0], "selection", row)?,
                    get(path, &sel, r[1], "selection", row)?,
                );
                out.push(pair(row, scene, a, scene, b, f64::NAN));
            }
        }
        PairFileKind::AllMetadata => {
            let mut z = Npz::open(path, limits)?;
            let scenes = strings(path, &z.array("scenes")?, "scenes")?;
            let ids = z.array("sceneids")?.to_i64().map_err(|e| ie("sceneids", e))?;
            let images = strings(path, &z.array("images")?, "images")?;
            if ids.len() != images.len() {
                return Err(import_err(
                    path,
                    format!("sceneids has {} entries, images {}", ids.len(), images.len()),
                ));
            }
            let (p, k) = int_rows(path, &z.array("pairs")?, "pairs", 2)?;
            let scene_of = |row, i: i64| -> Result<&str, PairsError> {
                let s = usize::try_from(i).ok().and_then(|i| ids.get(i)).copied().unwrap_or(-1);
                get(path, &scenes, s, "scene", row)
            };
            for (row, r) in p.chunks_exact(k).enumerate() {
                let (a, b) = (
                    get(path, &images, r[0], "image", row)?,
                    get(path, &images, r[1], "image", row)?,
                );
                out.push(pair(row, scene_of(row, r[0])?, a, scene_of(row, r[1])?, b, f64::NAN));
            }
        }
        PairFileKind::MegaDepth => {
            let mut z = Npz::open(path, limits)?;
            let scenes = strings(path, &z.array("scenes")?, "scenes")?;
            let images = strings(path, &z.array("images")?, "images")?;
            let p = z.array("pairs")?;
            let s = p.field_i64("scene_id").map_err(|e| ie("pairs.scene_id", e))?;
            let a = p.field_i64("im1_id").map_err(|e| ie("pairs.im1_id", e))?;
            let b = p.field_i64("im2_id").map_err(|e| ie("pairs.im2_id", e))?;
            let sc = p.field_f64("score").map_err(|e| ie("pairs.score", e))?;
            for row in 0..s.len() {
                let scene = get(path, &scenes, s[row], "scene", row)?;
                let (na, nb) = (
                    get(path, &images, a[row], "image", row)?,
                    get(path, &images, b[row], "image", row)?,
                );
                out.push(pair(row, scene, na, scene, nb, sc[row]));
            }
        }
        PairFileKind::BlendedMvs => {
            let p = read_npy(path, limits)?;
            let f = structured_fields(path, &p, 5)?;
            let col = |i: usize| p.field_i64(&f[i]).map_err(|e| ie(&f[i], e));
            let (hi, lo, a, b) = (col(0)?, col(1)?, col(2)?, col(3)?);
            let sc = p.field_f64(&f[4]).map_err(|e| ie(&f[4], e))?;
            for row in 0..hi.len() {
                let scene = format!("{:08x}{:016x}", hi[row], lo[row]);
                out.push(pair(
                    row,
                    &scene,
                    &format!("{:08}", a[row]),
                    &scene,
                    &format!("{:08}", b[row]),
                    sc[row],
                ));
            }
        }
        PairFileKind::StaticThings3D => {
            let p = read_npy(path, limits)?;
            let f = structured_fields(path, &p, 6)?;
            let s = |i: usize| p.field_strings(&f[i]).map_err(|e| ie(&f[i], e));
            let n = |i: usize| p.field_i64(&f[i]).map_err(|e| ie(&f[i], e));
            let (scene, seq, c1, i1, c2, i2) = (s(0)?, n(1)?, s(2)?, n(3)?, s(4)?, n(5)?);
            let cam = |c: &str, row| match c {
                "l" => Ok("left"),
                "r" => Ok("right"),
                _ => Err(import_err(path, format!("pair row {row}: camera {c:?} is not l or r"))),
            };
            for row in 0..scene.len() {
                let sc = format!("TRAIN/{}/{:04}", scene[row], seq[row]);
                let a = format!("{}/{:04}", cam(&c1[row], row)?, i1[row]);
                let b = format!("{}/{:04}", cam(&c2[row], row)?, i2[row]);
                out.push(pair(row, &sc, &a, &sc, &b, f64::NAN));
            }
        }
        PairFileKind::Waymo => {
            let mut z = Npz::open(path, limits)?;
            let scenes = strings(path, &z.array("scenes")?, "scenes")?;
            let frames = strings(path, &z.array("frames")?, "frames")?;
            let (p, k) = int_rows(path, &z.array("pairs")?, "pairs", 3)?;
            for (row, r) in p.chunks_exact(k).enumerate() {
                let scene = get(path, &scenes, r[0], "scene", row)?;
                let (a, b) = (
                    get(path, &frames, r[1], "frame", row)?,
                    get(path, &frames, r[2], "frame", row)?,
                );
                out.push(pair(row, scene, a, scene, b, f64::NAN));
            }
        }
        PairFileKind::RealEstate10K => {
            let mut z = Npz::open(path, limits)?;
            let a = z.array("img_pairs")?;
            if !matches!(a.shape.as_slice(), [_, 2]) {
                return Err(import_err(
                    path,
                    format!("img_pairs: shape {:?}, expected (N, 2)", a.shape),
                ));
            }
            let paths = strings(path, &a, "img_pairs")?;
            let split = |p: &str| match p.rsplit_once('/') {
                Some((s, n)) => (s.to_string(), n.to_string()),
                None => (String::new(), p.to_string()),
            };
            for (row, r) in paths.chunks_exact(2).enumerate() {
                let ((sa, na), (sb, nb)) = (split(&r[0]), split(&r[1]));
                out.push(pair(row, &sa, &na, &sb, &nb, f64::NAN));
            }
        }
    }
    Ok(out)
}

/// Resolve upstream pairs to pair-table rows (`source = "imported"`; overlaps, correspondences,
/// rotation and baseline NaN / 0: run mining on the resolved pairs to fill them).
pub fn resolve_pairs(
    dataset: &str,
    split: &str,
    pairs: &[UpstreamPair],
    resolver: &dyn ViewResolver,
) -> (Vec<PairRow>, ImportReport) {
    let mut rows = Vec::new();
    let mut report = ImportReport { total: pairs.len(), ..ImportReport::default() };
    let mut missing = std::collections::BTreeSet::new();
    for p in pairs {
        match (resolver.resolve(&p.a), resolver.resolve(&p.b)) {
            (Some(a), Some(b)) => {
                report.resolved += 1;
                rows.push(PairRow {
                    dataset: dataset.to_string(),
                    split: split.to_string(),
                    scene: a.scene.clone(),
                    view_a: a.id,
                    view_b: b.id,
                    overlap_ab: f64::NAN,
                    overlap_ba: f64::NAN,
                    corr_ab: 0,
                    corr_ba: 0,
                    buckets: a.buckets & b.buckets,
                    source: "imported".to_string(),
                    rotation_deg: f64::NAN,
                    baseline: f64::NAN,
                    score: p.score,
                });
            }
            (ra, rb) => {
                report.unresolved_pairs += 1;
                if ra.is_none() {
                    missing.insert(p.a.clone());
                }
                if rb.is_none() {
                    missing.insert(p.b.clone());
                }
            }
        }
    }
    report.unresolved_refs = missing.into_iter().collect();
    (rows, report)
}
