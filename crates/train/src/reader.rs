//! The training-shard reader: open a manifest, get a view (metadata or decoded at a bucket),
//! get a pair at a bucket with poses and ground-truth correspondences.
//!
//! A bucket is requested by its short side (384, 336, 288, 256, 160); each view is delivered
//! in its own orientation (`512 x s` landscape, `s x 512` portrait). Delivered image =
//! [`crate::layout::bucket_crop`] of the decoded canonical JPEG; delivered points = the same
//! crop of the canonical stride-8 grid (offsets / 8); delivered K = canonical K with
//! `cx -= left`, `cy -= top`.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use geloc_core::resolution::CropBox;
use geloc_core::{Bucket, Cam1FromCam2, Cam2FromCam1, Intrinsics, WorldFromCam};
use geloc_corr3d2d::DepthTestConfig;
use geloc_shard::{DType, ReadOptions, Record, ShardSet};
use nalgebra::Matrix4;

use crate::corr::{correspondences, Correspondences};
use crate::layout::{bucket_crop, mask_sides, oriented};
use crate::schema::{ViewMeta, FIELDS, FLAG_HAS_DEPTH, FLAG_METRIC, FLAG_PORTRAIT, SCHEMA_NAME};
use crate::TrainError;

/// A training-shard set opened from its manifest.
#[derive(Debug)]
pub struct TrainSet {
    set: ShardSet,
    path: PathBuf,
    points_f16: bool,
}

/// Everything about a view except its pixels and points.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewInfo {
    /// Global record id in the set.
    pub id: u64,
    /// Key `dataset/scene/frame`.
    pub key: String,
    /// Canonical image width.
    pub width: usize,
    /// Canonical image height.
    pub height: usize,
    /// K of the canonical image.
    pub k: Intrinsics,
    /// Camera-to-world pose.
    pub world_from_cam: WorldFromCam,
    /// The stored 4x4 camera-to-world matrix, row-major, exactly as written.
    pub world_from_cam_rows: [f64; 16],
    /// Metric depth / translation.
    pub metric: bool,
    /// Has depth (and so points).
    pub has_depth: bool,
    /// Portrait orientation.
    pub portrait: bool,
    /// Short sides of the buckets the view serves, largest first.
    pub served: Vec<usize>,
    /// Provenance (ids, source size, DUSt3R plan).
    pub meta: ViewMeta,
}

impl ViewInfo {
    /// The bucket of short side `short` in this view's orientation, if the view serves it.
    pub fn bucket(&self, short: usize) -> Result<Bucket, TrainError> {
        let b = oriented(short, self.portrait)?;
        if !self.served.contains(&short) {
            return Err(TrainError::NotServed {
                key: self.key.clone(),
                bucket: b,
                served: self.served.clone(),
            });
        }
        Ok(b)
    }

    /// The crop of the canonical image to a served bucket (offsets multiples of 8).
    pub fn crop(&self, short: usize) -> Result<CropBox, TrainError> {
        bucket_crop(self.width, self.height, self.bucket(short)?)
    }

    /// K of the image delivered at a served bucket.
    pub fn k_at(&self, short: usize) -> Result<Intrinsics, TrainError> {
        Ok(self.crop(short)?.intrinsics(&self.k))
    }
}

/// A view delivered at a bucket.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSample {
    /// Metadata.
    pub info: ViewInfo,
    /// The bucket (in the view's orientation).
    pub bucket: Bucket,
    /// The crop of the canonical image that was delivered.
    pub crop: CropBox,
    /// K of the delivered image.
    pub k: Intrinsics,
    /// RGB `height x width x 3` u8 (width, height = the bucket's).
    pub rgb: Vec<u8>,
    /// Grid rows (`height / 8`); 0 without depth.
    pub rows: usize,
    /// Grid columns (`width / 8`); 0 without depth.
    pub cols: usize,
    /// Row-major camera-frame points of grid point (r, c) = pixel (8c + 4, 8r + 4); NaN where
    /// invalid. Empty without depth.
    pub points: Vec<[f32; 3]>,
    /// Row-major validity (1 valid, 0 invalid). Empty without depth.
    pub valid: Vec<u8>,
}

/// A pair delivered at a bucket.
#[derive(Debug, Clone, PartialEq)]
pub struct PairSample {
    /// View 1.
    pub view1: ViewSample,
    /// View 2.
    pub view2: ViewSample,
    /// Maps camera-1 points into camera 2: `inv(world_from_cam2) * world_from_cam1`.
    pub cam2_from_cam1: Cam2FromCam1,
    /// Maps camera-2 points into camera 1 (ReLoc3R's `pose2to1`).
    pub cam1_from_cam2: Cam1FromCam2,
    /// Ground-truth correspondences of view 1's grid in view 2 (`None` if either view has no
    /// depth).
    pub corr: Option<Correspondences>,
}

/// Field indices in [`FIELDS`] order.
pub(crate) mod f {
    pub const JPEG: usize = 0;
    pub const SIZE: usize = 1;
    pub const K: usize = 2;
    pub const POSE: usize = 3;
    pub const POINTS: usize = 4;
    pub const VALID: usize = 5;
    pub const FLAGS: usize = 6;
    pub const BUCKETS: usize = 7;
    pub const META: usize = 8;
}

impl TrainSet {
    /// Open the set whose manifest is `manifest` (shards are validated on open; record
    /// checksums on every read).
    pub fn open(manifest: impl AsRef<Path>) -> Result<Self, TrainError> {
        Self::open_with(manifest, ReadOptions::default())
    }

    /// [`TrainSet::open`] with explicit limits / verify policy.
    pub fn open_with(manifest: impl AsRef<Path>, opts: ReadOptions) -> Result<Self, TrainError> {
        let path = manifest.as_ref().to_path_buf();
        let set = ShardSet::open(&path, opts)?;
        let s = set.schema();
        let wrong = |detail: String| TrainError::WrongSchema { path: path.clone(), detail };
        if s.name != SCHEMA_NAME {
            return Err(wrong(format!("schema name '{}', expected '{SCHEMA_NAME}'", s.name)));
        }
        let names: Vec<&str> = s.fields.iter().map(|x| x.name.as_str()).collect();
        if names != FIELDS {
            return Err(wrong(format!("fields {names:?}, expected {FIELDS:?}")));
        }
        let points_f16 = match s.fields[f::POINTS].dtype {
            DType::F16 => true,
            DType::F32 => false,
            d => return Err(wrong(format!("points dtype {}", d.name()))),
        };
        Ok(Self { set, path, points_f16 })
    }

    /// Manifest path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The underlying shard set.
    pub fn shard_set(&self) -> &ShardSet {
        &self.set
    }

    /// Number of views.
    pub fn len(&self) -> u64 {
        self.set.len()
    }

    /// True when the set holds no views.
    pub fn is_empty(&self) -> bool {
        self.set.is_empty()
    }

    /// Global id of the view with this key.
    pub fn find(&self, key: &str) -> Option<u64> {
        self.set.find_key(key)
    }

    /// Global id of a key, or [`TrainError::NoSuchView`].
    pub fn id_of(&self, key: &str) -> Result<u64, TrainError> {
        self.find(key).ok_or_else(|| TrainError::NoSuchView(key.into()))
    }

    /// The record of view `id` and its shard's path, checksum verified (a mismatch names
    /// shard and record).
    pub(crate) fn record(&self, id: u64) -> Result<(Record<'_>, &Path), TrainError> {
        let rec = self.set.get(id)?;
        let shard = self.set.locate(id).and_then(|(i, _)| self.set.shards().get(i));
        Ok((rec, shard.map_or(Path::new("<unknown>"), |r| r.path())))
    }

    /// Metadata of view `id`.
    pub fn info(&self, id: u64) -> Result<ViewInfo, TrainError> {
        let (rec, shard) = self.record(id)?;
        parse_info(&rec, shard, id)
    }

    /// View `id` delivered at the bucket of short side `short`.
    pub fn view(&self, id: u64, short: usize) -> Result<ViewSample, TrainError> {
        let (rec, shard) = self.record(id)?;
        let info = parse_info(&rec, shard, id)?;
        let bucket = info.bucket(short)?;
        let crop = info.crop(short)?;
        let mut rgb = vec![0u8; crop.width * crop.height * 3];
        let mut scratch = Vec::new();
        decode_crop(&rec, shard, &info, &crop, &mut rgb, &mut scratch)?;
        let (rows, cols) = if info.has_depth { (crop.height / 8, crop.width / 8) } else { (0, 0) };
        let mut flat = vec![0f32; rows * cols * 3];
        let mut valid = vec![0u8; rows * cols];
        if info.has_depth {
            self.crop_points(&rec, shard, &info, &crop, &mut flat, &mut valid)?;
        }
        let points = flat.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
        let k = crop.intrinsics(&info.k);
        Ok(ViewSample { info, bucket, crop, k, rgb, rows, cols, points, valid })
    }

    /// Pair (view `id1`, view `id2`) at the bucket of short side `short`, correspondences
    /// with depth test `cfg`.
    pub fn pair(
        &self,
        id1: u64,
        id2: u64,
        short: usize,
        cfg: &DepthTestConfig,
    ) -> Result<PairSample, TrainError> {
        let view1 = self.view(id1, short)?;
        let view2 = self.view(id2, short)?;
        let w1 = view1.info.world_from_cam;
        let w2 = view2.info.world_from_cam;
        let cam2_from_cam1 = geloc_core::transform::cam2_from_cam1(&w1, &w2);
        let cam1_from_cam2 = geloc_core::transform::cam1_from_cam2(&w1, &w2);
        let corr = if view1.info.has_depth && view2.info.has_depth {
            let p1: Vec<f32> = view1.points.iter().flatten().copied().collect();
            let p2: Vec<f32> = view2.points.iter().flatten().copied().collect();
            let g1 = crate::corr::Grid {
                rows: view1.rows,
                cols: view1.cols,
                points: &p1,
                valid: &view1.valid,
            };
            let g2 = crate::corr::Grid {
                rows: view2.rows,
                cols: view2.cols,
                points: &p2,
                valid: &view2.valid,
            };
            Some(correspondences(&g1, &g2, &cam2_from_cam1, &view2.k, cfg)?)
        } else {
            None
        };
        Ok(PairSample { view1, view2, cam2_from_cam1, cam1_from_cam2, corr })
    }

    /// Copy the crop's part of the canonical points grid into `points` (`rows*cols*3`) and
    /// `valid` (`rows*cols`).
    pub(crate) fn crop_points(
        &self,
        rec: &Record<'_>,
        shard: &Path,
        info: &ViewInfo,
        crop: &CropBox,
        points: &mut [f32],
        valid: &mut [u8],
    ) -> Result<(), TrainError> {
        let bad = |field: &'static str, detail: String| TrainError::BadRecord {
            shard: shard.to_path_buf(),
            record: rec.id(),
            field,
            detail,
        };
        let pf = rec.field_at(f::POINTS)?;
        let vf = rec.field_at(f::VALID)?;
        let (grows, gcols) = (info.height / 8, info.width / 8);
        if pf.shape() != [grows as u32, gcols as u32, 3]
            || vf.shape() != [grows as u32, gcols as u32]
        {
            return Err(bad(
                "points",
                format!("shape {:?} for a {}x{} image", pf.shape(), info.width, info.height),
            ));
        }
        let (rows, cols, r0, c0) = (crop.height / 8, crop.width / 8, crop.top / 8, crop.left / 8);
        if points.len() != rows * cols * 3 || valid.len() != rows * cols {
            return Err(TrainError::Batch(format!("point buffers for a {rows}x{cols} grid")));
        }
        let raw: Cow<'_, [u8]> = pf.raw()?;
        let vraw: Cow<'_, [u8]> = vf.raw()?;
        let item = if self.points_f16 { 2 } else { 4 };
        for r in 0..rows {
            let src = ((r0 + r) * gcols + c0) * 3 * item;
            let bytes = &raw[src..src + cols * 3 * item];
            let dst = &mut points[r * cols * 3..(r + 1) * cols * 3];
            if self.points_f16 {
                for (d, b) in dst.iter_mut().zip(bytes.chunks_exact(2)) {
                    *d = half::f16::from_le_bytes([b[0], b[1]]).to_f32();
                }
            } else {
                for (d, b) in dst.iter_mut().zip(bytes.chunks_exact(4)) {
                    *d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
            let vs = (r0 + r) * gcols + c0;
            valid[r * cols..(r + 1) * cols].copy_from_slice(&vraw[vs..vs + cols]);
        }
        Ok(())
    }
}

fn numeric<T: geloc_shard::Element>(
    rec: &Record<'_>,
    shard: &Path,
    i: usize,
    n: usize,
) -> Result<Vec<T>, TrainError> {
    let v: Vec<T> = rec.field_at(i)?.to_vec()?;
    if v.len() != n {
        return Err(TrainError::BadRecord {
            shard: shard.to_path_buf(),
            record: rec.id(),
            field: FIELDS[i],
            detail: format!("{} values, expected {n}", v.len()),
        });
    }
    Ok(v)
}

/// Parse the non-pixel fields of a record.
pub(crate) fn parse_info(rec: &Record<'_>, shard: &Path, id: u64) -> Result<ViewInfo, TrainError> {
    let bad = |field: &'static str, detail: String| TrainError::BadRecord {
        shard: shard.to_path_buf(),
        record: rec.id(),
        field,
        detail,
    };
    let size: Vec<u32> = numeric(rec, shard, f::SIZE, 2)?;
    let (width, height) = (size[0] as usize, size[1] as usize);
    if width % 16 != 0 || height % 16 != 0 || width.max(height) != 512 {
        return Err(bad(
            "size",
            format!("{width}x{height} is not a bucket-aligned canonical size"),
        ));
    }
    let kv: Vec<f64> = numeric(rec, shard, f::K, 4)?;
    let k = Intrinsics::new(kv[0], kv[1], kv[2], kv[3]).map_err(|e| bad("K", e.to_string()))?;
    let pv: Vec<f64> = numeric(rec, shard, f::POSE, 16)?;
    let mut world_from_cam_rows = [0f64; 16];
    world_from_cam_rows.copy_from_slice(&pv);
    let m = Matrix4::from_row_slice(&pv);
    let world_from_cam =
        WorldFromCam::from_matrix4(&m).map_err(|e| bad("world_from_cam", e.to_string()))?;
    let flags: Vec<u32> = numeric(rec, shard, f::FLAGS, 1)?;
    let mask: Vec<u16> = numeric(rec, shard, f::BUCKETS, 1)?;
    let meta: ViewMeta = serde_json::from_str(&rec.field_at(f::META)?.utf8()?)
        .map_err(|e| bad("meta", e.to_string()))?;
    let portrait = flags[0] & FLAG_PORTRAIT != 0;
    if portrait != (height > width) {
        return Err(bad("flags", format!("portrait flag disagrees with {width}x{height}")));
    }
    let served = mask_sides(mask[0]);
    match served.first() {
        Some(&s) if s == width.min(height) => {}
        _ => {
            return Err(bad("buckets", format!("mask {:#x} for a {width}x{height} image", mask[0])))
        }
    }
    Ok(ViewInfo {
        id,
        key: rec.key().to_owned(),
        width,
        height,
        k,
        world_from_cam,
        world_from_cam_rows,
        metric: flags[0] & FLAG_METRIC != 0,
        has_depth: flags[0] & FLAG_HAS_DEPTH != 0,
        portrait,
        served,
        meta,
    })
}

/// Decode the canonical JPEG and copy `crop` of it into `out` (`crop.height x crop.width x
/// 3`); `scratch` holds the full image when the crop is smaller.
pub(crate) fn decode_crop(
    rec: &Record<'_>,
    shard: &Path,
    info: &ViewInfo,
    crop: &CropBox,
    out: &mut [u8],
    scratch: &mut Vec<u8>,
) -> Result<(), TrainError> {
    let jerr =
        |detail: String| TrainError::Jpeg { shard: shard.to_path_buf(), record: rec.id(), detail };
    let jf = rec.field_at(f::JPEG)?;
    let bytes = jf.stored();
    if out.len() != crop.width * crop.height * 3 {
        return Err(TrainError::Batch(format!(
            "RGB buffer of {} bytes for {}x{}",
            out.len(),
            crop.width,
            crop.height
        )));
    }
    let (w, h) = (info.width, info.height);
    if (crop.width, crop.height) == (w, h) {
        return crate::jpeg::decode_rgb_into(bytes, w, h, out).map_err(|e| jerr(e.to_string()));
    }
    scratch.resize(w * h * 3, 0);
    crate::jpeg::decode_rgb_into(bytes, w, h, scratch).map_err(|e| jerr(e.to_string()))?;
    let row = crop.width * 3;
    for r in 0..crop.height {
        let s = ((crop.top + r) * info.width + crop.left) * 3;
        out[r * row..(r + 1) * row].copy_from_slice(&scratch[s..s + row]);
    }
    Ok(())
}
