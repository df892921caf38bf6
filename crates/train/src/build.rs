//! The training-shard builder behind `geloc build`: pairs -> the views they use and the
//! buckets each view serves -> one record per view (canonical JPEG, stride-8 points, K, pose,
//! ids, flags), scene-clustered, partitioned by scene, resumable.
//!
//! Order: scenes in bytewise order of `dataset/scene`, views of a scene in key order. A scene
//! belongs to partition `xxh3(scene key) % N`. The pairs are read scene by scene
//! ([`PairSource::scenes`]) and each scene is built and written before the next is read.
//! Views of one scene are prepared in parallel (rayon, windows of [`VIEW_WINDOW`]) and
//! pushed in order, so the output is byte-identical for any thread count. A rerun keeps the
//! completed shards of an interrupted run (the shard set writer verifies them), checks that
//! they hold exactly the views this input puts first, and continues after them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use geloc_core::resolution::apply::{apply_plan_depth, apply_plan_rgb};
use geloc_core::resolution::Filter;
use geloc_corr3d2d::{unproject_grid, UnprojectConfig};
use geloc_shard::{
    Manifest, OwnedRecord, RecordBuilder, Schema, SetOptions, ShardReader, ShardSetWriter,
};
use rayon::prelude::*;

use crate::layout::{bucket_bit, canonical_plan, is_portrait, mask_sides, serves, CoverPolicy};
use crate::schema::{
    train_schema, PointsDType, ViewMeta, FLAG_HAS_DEPTH, FLAG_METRIC, FLAG_PORTRAIT,
};
use crate::source::{
    scene_of, split_key, PairEntry, PairSource, ScenePairs, SourceView, ViewSource,
};
use crate::TrainError;

/// Options of a build.
#[derive(Debug, Clone)]
pub struct BuildOptions {
    /// Aspect-ratio policy (default cover-and-crop).
    pub policy: CoverPolicy,
    /// Points precision (default f32).
    pub points: PointsDType,
    /// JPEG quality 1..=100 of the canonical images (default 90, as DUSt3R's own MegaDepth
    /// preprocessing writes; docs/TRAINING_SHARDS.md).
    pub jpeg_quality: u8,
    /// Chroma subsampling of the canonical images (default 4:2:0; docs/TRAINING_SHARDS.md).
    pub jpeg_subsampling: crate::jpeg::Subsampling,
    /// Partition `(i, n)`: build only scenes with `xxh3(scene) % n == i` (default (0, 1)).
    pub partition: (u64, u64),
    /// Depth range of valid points.
    pub unproject: UnprojectConfig,
    /// Shard set options (prefix, target shard size, fsync).
    pub set: SetOptions,
}

impl BuildOptions {
    /// The JPEG settings of the canonical images.
    pub fn jpeg(&self) -> crate::jpeg::JpegSettings {
        crate::jpeg::JpegSettings { quality: self.jpeg_quality, subsampling: self.jpeg_subsampling }
    }
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self {
            policy: CoverPolicy::default(),
            points: PointsDType::default(),
            jpeg_quality: crate::jpeg::JpegSettings::default().quality,
            jpeg_subsampling: crate::jpeg::Subsampling::default(),
            partition: (0, 1),
            unproject: UnprojectConfig::default(),
            set: SetOptions { prefix: "train".into(), ..SetOptions::default() },
        }
    }
}

/// What a build did.
#[derive(Debug, Clone)]
pub struct BuildSummary {
    /// Views written by this run.
    pub views_written: u64,
    /// Views kept from an interrupted earlier run.
    pub views_resumed: u64,
    /// Views that serve no bucket under the policy (not written).
    pub views_not_served: u64,
    /// Scenes in this partition.
    pub scenes: u64,
    /// Pairs read.
    pub pairs: u64,
    /// (pair, bucket) combinations dropped because a view does not serve the bucket.
    pub pair_buckets_dropped: u64,
    /// The committed manifest.
    pub manifest: Manifest,
}

/// The scene partition of a scene key `dataset/scene` (the shared function of every stage,
/// [`geloc_core::partition`]).
pub fn partition_of(scene: &str, n: u64) -> u64 {
    geloc_core::partition::partition_of_key(scene, n)
}

/// Views prepared in parallel at a time, at most (bounds the records held before they are
/// written: a scene of many views is done in windows of this many, in order).
pub const VIEW_WINDOW: usize = 64;

/// Build training shards into `out` (a shard set directory with `manifest.json`).
///
/// Streams scene by scene ([`PairSource::scenes`]): one scene's pairs and requested views,
/// and at most [`VIEW_WINDOW`] prepared records, are held at a time (docs/TRAINING_SHARDS.md,
/// "Memory").
pub fn build(
    views: &dyn ViewSource,
    pairs: &dyn PairSource,
    out: &Path,
    opts: &BuildOptions,
) -> Result<BuildSummary, TrainError> {
    let (part, nparts) = opts.partition;
    if nparts == 0 || part >= nparts {
        return Err(TrainError::Option(format!("partition {part}/{nparts}: need i < N, N > 0")));
    }
    if !(1..=100).contains(&opts.jpeg_quality) {
        return Err(TrainError::Option(format!(
            "jpeg quality {} not in 1..=100",
            opts.jpeg_quality
        )));
    }
    let scenes = pairs.scenes()?;
    let schema = train_schema(opts.points)?;
    let mut writer = ShardSetWriter::create(out, &schema, opts.set.clone())?;
    let resumed = writer.skip_committed()?;
    let mut kept = KeptRecords::new(out, &opts.set.prefix, resumed);

    let (mut written, mut not_served, mut nscenes, mut npairs, mut dropped) = (0, 0, 0, 0, 0);
    let mut last: Option<String> = None;
    for sp in scenes {
        let sp = sp?;
        if last.as_ref().is_some_and(|l| *l >= sp.scene) {
            let d = format!("scene '{}' after '{}'", sp.scene, last.unwrap_or_default());
            return Err(TrainError::Option(format!("pair source: scenes out of order: {d}")));
        }
        npairs += sp.pairs.len() as u64;
        let requested = requested_views(&sp)?;
        last = Some(sp.scene.clone());
        if partition_of(&sp.scene, nparts) != part || requested.is_empty() {
            continue;
        }
        nscenes += 1;
        let list: Vec<(&str, u16)> = requested.iter().map(|(k, &m)| (k.as_str(), m)).collect();
        let skip = kept.consume(&list)?;
        // Served mask of every view of the scene (kept views: as requested).
        let mut served: BTreeMap<&str, u16> = list[..skip].iter().copied().collect();
        for window in list[skip..].chunks(VIEW_WINDOW) {
            let recs: Vec<Result<Option<(OwnedRecord, u16)>, TrainError>> =
                window.par_iter().map(|&(k, m)| make_record(views, &schema, k, m, opts)).collect();
            for (&(k, _), r) in window.iter().zip(recs) {
                match r? {
                    Some((rec, mask)) => {
                        writer.push(&rec)?;
                        served.insert(k, mask);
                        written += 1;
                    }
                    None => not_served += 1,
                }
            }
        }
        dropped += dropped_pair_buckets(&sp.pairs, &served)?;
    }
    kept.finish()?;
    let manifest = writer.finish()?;
    Ok(BuildSummary {
        views_written: written,
        views_resumed: resumed,
        views_not_served: not_served,
        scenes: nscenes,
        pairs: npairs,
        pair_buckets_dropped: dropped,
        manifest,
    })
}

/// Requested bucket mask of every view of one scene's pairs, in key order. Both views of a
/// pair must be views of the scene.
fn requested_views(sp: &ScenePairs) -> Result<BTreeMap<String, u16>, TrainError> {
    let mut requested: BTreeMap<String, u16> = BTreeMap::new();
    for p in &sp.pairs {
        let mut mask = 0u16;
        for &s in &p.short_sides {
            mask |= bucket_bit(s)?;
        }
        for k in [&p.a, &p.b] {
            if scene_of(k)? != sp.scene {
                return Err(TrainError::BadKey {
                    key: k.clone(),
                    detail: format!(
                        "pair '{}' / '{}' of scene '{}' names a view of another scene",
                        p.a, p.b, sp.scene
                    ),
                });
            }
            *requested.entry(k.clone()).or_default() |= mask;
        }
    }
    Ok(requested)
}

/// (pair, bucket) combinations of `pairs` that a view does not serve, for pairs whose views
/// are both in `served`.
fn dropped_pair_buckets(
    pairs: &[PairEntry],
    served: &BTreeMap<&str, u16>,
) -> Result<u64, TrainError> {
    let mut dropped = 0u64;
    for p in pairs {
        let (Some(ma), Some(mb)) = (served.get(p.a.as_str()), served.get(p.b.as_str())) else {
            continue;
        };
        for &s in &p.short_sides {
            if ma & mb & bucket_bit(s)? == 0 {
                dropped += 1;
            }
        }
    }
    Ok(dropped)
}

/// The records an interrupted earlier run committed, read back key by key (one shard open at
/// a time) and matched against the views this input puts first, scene by scene: they must be
/// those views in order (views between them are ones the policy does not serve).
struct KeptRecords<'a> {
    out: &'a Path,
    prefix: &'a str,
    left: u64,
    shard: usize,
    reader: Option<(ShardReader, u64)>,
    matched: u64,
}

impl<'a> KeptRecords<'a> {
    fn new(out: &'a Path, prefix: &'a str, n: u64) -> Self {
        Self { out, prefix, left: n, shard: 0, reader: None, matched: 0 }
    }

    fn bad(&self, detail: String) -> TrainError {
        TrainError::Resume { path: PathBuf::from(self.out), detail }
    }

    /// Key of the next kept record, if any remain.
    fn peek(&mut self) -> Result<Option<String>, TrainError> {
        while self.left > 0 {
            if let Some((r, id)) = &self.reader {
                if *id < r.len() {
                    return Ok(Some(r.key(*id)?.to_owned()));
                }
                self.reader = None;
                self.shard += 1;
                continue;
            }
            let path = self.out.join(geloc_shard::shard_file_name(self.prefix, self.shard));
            self.reader = Some((ShardReader::open(path)?, 0));
        }
        Ok(None)
    }

    fn advance(&mut self) {
        if let Some((_, id)) = &mut self.reader {
            *id += 1;
        }
        self.left -= 1;
        self.matched += 1;
    }

    /// How many views of `list` (one scene, in build order) the kept records cover: past the
    /// last one they hold, or all of them when the kept records go on in a later scene.
    fn consume(&mut self, list: &[(&str, u16)]) -> Result<usize, TrainError> {
        let mut pos = 0usize;
        while let Some(key) = self.peek()? {
            match list[pos..].iter().position(|&(k, _)| k == key) {
                Some(j) => {
                    pos += j + 1;
                    self.advance();
                }
                None => return Ok(list.len()),
            }
        }
        Ok(pos)
    }

    /// Every kept record must have been matched.
    fn finish(mut self) -> Result<(), TrainError> {
        match self.peek()? {
            Some(key) => {
                let kept = self.matched;
                Err(self.bad(format!("kept record {kept} '{key}' is not next in the input")))
            }
            None => Ok(()),
        }
    }
}

/// One view's record, or `None` when it serves no requested bucket under the policy.
fn make_record(
    views: &dyn ViewSource,
    schema: &Schema,
    key: &str,
    requested: u16,
    opts: &BuildOptions,
) -> Result<Option<(OwnedRecord, u16)>, TrainError> {
    let v = views.view(key)?;
    check_view(key, &v)?;
    let mut mask = 0u16;
    for s in mask_sides(requested) {
        if serves(v.width, v.height, &v.k, s, opts.policy)? {
            mask |= bucket_bit(s)?;
        }
    }
    let Some(&short) = mask_sides(mask).first() else { return Ok(None) };
    let plan = canonical_plan(v.width, v.height, &v.k, short)?;
    let rgb = apply_plan_rgb(&v.rgb, v.width, v.height, &plan, Filter::dust3r(plan.rescale.scale))?;
    let (w, h) = plan.output_size();
    let k = plan.intrinsics;
    let jpeg = crate::jpeg::encode_rgb(&rgb, w, h, &opts.jpeg()).map_err(|e| TrainError::Jpeg {
        shard: "<build>".into(),
        record: 0,
        detail: format!("{key}: {e}"),
    })?;
    let (points, valid, dims) = match &v.depth {
        Some(d) => {
            let dc = apply_plan_depth(d, &plan)?;
            let g = unproject_grid(&dc, &k, &opts.unproject)?;
            let mut p = Vec::with_capacity(g.points.len() * 3);
            for (q, &ok) in g.points.iter().zip(&g.valid) {
                if ok {
                    p.extend(q.iter().map(|&x| x as f32));
                } else {
                    p.extend([f32::NAN; 3]);
                }
            }
            let valid: Vec<u8> = g.valid.iter().map(|&b| u8::from(b)).collect();
            (p, valid, [g.rows as u32, g.cols as u32])
        }
        None => (Vec::new(), Vec::new(), [0, 0]),
    };
    let mut flags = 0u32;
    if v.metric {
        flags |= FLAG_METRIC;
    }
    if v.depth.is_some() {
        flags |= FLAG_HAS_DEPTH;
    }
    if is_portrait(v.width, v.height, &v.k)? {
        flags |= FLAG_PORTRAIT;
    }
    let (dataset, scene, frame) = split_key(key)?;
    let meta = ViewMeta {
        dataset: dataset.into(),
        scene: scene.into(),
        frame: frame.into(),
        source_size: [v.width, v.height],
        pp_crop: [plan.pp_crop.left, plan.pp_crop.top, plan.pp_crop.width, plan.pp_crop.height],
        scale: plan.rescale.scale,
        final_crop: [
            plan.final_crop.left,
            plan.final_crop.top,
            plan.final_crop.width,
            plan.final_crop.height,
        ],
        jpeg_quality: opts.jpeg_quality,
        jpeg_subsampling: opts.jpeg_subsampling.name().into(),
    };
    let meta = serde_json::to_string(&meta)
        .map_err(|e| TrainError::Source { key: key.into(), detail: format!("meta: {e}") })?;
    let mut b = RecordBuilder::new(schema, key);
    b.bytes("jpeg", &jpeg)?
        .array("size", &[2], &[w as u32, h as u32])?
        .array("K", &[4], &[k.fx, k.fy, k.cx, k.cy])?
        .array("world_from_cam", &[4, 4], &v.world_from_cam_rows)?;
    match opts.points {
        PointsDType::F32 => b.array("points", &[dims[0], dims[1], 3], &points)?,
        PointsDType::F16 => {
            let p16: Vec<half::f16> = points.iter().map(|&x| half::f16::from_f32(x)).collect();
            b.array("points", &[dims[0], dims[1], 3], &p16)?
        }
    };
    b.array("valid", &[dims[0], dims[1]], &valid)?
        .array("flags", &[], &[flags])?
        .array("buckets", &[], &[mask])?
        .utf8("meta", &meta)?;
    Ok(Some((b.build()?, mask)))
}

fn check_view(key: &str, v: &SourceView) -> Result<(), TrainError> {
    let bad = |d: String| TrainError::Source { key: key.into(), detail: d };
    let n = v.width.checked_mul(v.height).and_then(|n| n.checked_mul(3));
    if n != Some(v.rgb.len()) {
        return Err(bad(format!("RGB has {} bytes for {}x{}x3", v.rgb.len(), v.width, v.height)));
    }
    let m = nalgebra::Matrix4::from_row_slice(&v.world_from_cam_rows);
    if (m - v.world_from_cam.matrix4()).abs().max() > 1e-9 {
        return Err(bad("world_from_cam_rows disagrees with world_from_cam".into()));
    }
    if let Some(d) = &v.depth {
        if (d.width(), d.height()) != (v.width, v.height) {
            return Err(bad(format!(
                "depth {}x{} differs from RGB {}x{}",
                d.width(),
                d.height(),
                v.width,
                v.height
            )));
        }
    }
    Ok(())
}
