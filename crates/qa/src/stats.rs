//! What the report shows besides the checker's rows: per dataset and per scene, views ingested
//! and skipped (with the ingest log's reasons), depth validity and range, metric or not (from a
//! view store and its `ingest_log.json`, or from the views of a training-shard set); pairs per
//! overlap bin and per bucket of pair tables; draws per bucket of an epoch plan.
//! Every list is sorted (dataset, scene / label), so the report's bytes are deterministic.

use std::collections::BTreeMap;
use std::path::Path;

use geloc_core::Bucket;
use geloc_ingest::ingest_log::{IngestLog, INGEST_LOG_NAME};
use geloc_ingest::store::ViewStoreReader;
use geloc_pairs::table::PairRow;
use geloc_train::TrainSet;
use rayon::prelude::*;

use crate::{GridView, QaError};

/// Largest ingest log / epoch plan read (bytes).
pub const MAX_JSON: u64 = 1 << 30;

/// Per-scene view statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneStat {
    /// Dataset.
    pub dataset: String,
    /// Scene.
    pub scene: String,
    /// Split (empty when unknown).
    pub split: String,
    /// Views ingested (in the store, or in the shards).
    pub views: u64,
    /// Frames skipped at ingest, by reason (sorted by reason); scene-level reasons included.
    pub skipped: Vec<(String, u64)>,
    /// The whole scene was skipped at ingest.
    pub scene_skipped: bool,
    /// Views with depth.
    pub views_with_depth: u64,
    /// Depth samples of the views with depth: pixels (store) or stride-8 grid points (shards).
    pub depth_samples: u64,
    /// Valid (non-zero) depth samples.
    pub depth_valid: u64,
    /// Smallest valid depth (NaN: none).
    pub depth_min: f64,
    /// Largest valid depth (NaN: none).
    pub depth_max: f64,
    /// Metric depth / translation.
    pub metric: bool,
}

impl SceneStat {
    fn new(dataset: &str, scene: &str, metric: bool) -> Self {
        Self {
            dataset: dataset.into(),
            scene: scene.into(),
            split: String::new(),
            views: 0,
            skipped: Vec::new(),
            scene_skipped: false,
            views_with_depth: 0,
            depth_samples: 0,
            depth_valid: 0,
            depth_min: f64::NAN,
            depth_max: f64::NAN,
            metric,
        }
    }

    /// Valid depth samples / samples (NaN without depth).
    pub fn depth_valid_frac(&self) -> f64 {
        if self.depth_samples == 0 {
            f64::NAN
        } else {
            self.depth_valid as f64 / self.depth_samples as f64
        }
    }

    /// Frames skipped, all reasons.
    pub fn skipped_total(&self) -> u64 {
        self.skipped.iter().map(|s| s.1).sum()
    }

    /// `reason: n, ...` or `none` (as shown in the HTML and the parquet table).
    pub fn skip_text(&self) -> String {
        if self.skipped.is_empty() {
            return "none".into();
        }
        self.skipped.iter().map(|(r, n)| format!("{r}: {n}")).collect::<Vec<_>>().join(", ")
    }

    fn add_depth(&mut self, valid_depths: impl Iterator<Item = f64>, samples: u64) {
        self.views_with_depth += 1;
        self.depth_samples += samples;
        for z in valid_depths {
            self.depth_valid += 1;
            // f64::min / max return the other operand when one is NaN.
            self.depth_min = self.depth_min.min(z);
            self.depth_max = self.depth_max.max(z);
        }
    }

    fn merge(&mut self, o: &SceneStat) {
        self.views += o.views;
        self.views_with_depth += o.views_with_depth;
        self.depth_samples += o.depth_samples;
        self.depth_valid += o.depth_valid;
        self.depth_min = self.depth_min.min(o.depth_min);
        self.depth_max = self.depth_max.max(o.depth_max);
    }
}

/// Per-dataset totals of [`SceneStat`]s.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetStat {
    /// Totals (`scene` is empty; `skipped` sums the reasons over scenes).
    pub totals: SceneStat,
    /// Scenes listed.
    pub scenes: u64,
    /// Scenes skipped whole.
    pub scenes_skipped: u64,
}

/// Totals per dataset (sorted by dataset).
pub fn dataset_stats(scenes: &[SceneStat]) -> Vec<DatasetStat> {
    let mut m: BTreeMap<&str, (DatasetStat, BTreeMap<String, u64>)> = BTreeMap::new();
    for s in scenes {
        let (d, reasons) = m.entry(&s.dataset).or_insert_with(|| {
            let totals = SceneStat::new(&s.dataset, "", s.metric);
            (DatasetStat { totals, scenes: 0, scenes_skipped: 0 }, BTreeMap::new())
        });
        d.scenes += 1;
        d.scenes_skipped += u64::from(s.scene_skipped);
        d.totals.merge(s);
        for (r, n) in &s.skipped {
            *reasons.entry(r.clone()).or_default() += n;
        }
    }
    m.into_values()
        .map(|(mut d, reasons)| {
            d.totals.skipped = reasons.into_iter().collect();
            d
        })
        .collect()
}

/// Per-scene statistics of checker views (depth samples = stride-8 grid points; sorted).
pub fn scene_stats(views: &[GridView]) -> Vec<SceneStat> {
    let mut m: BTreeMap<(String, String), SceneStat> = BTreeMap::new();
    for v in views {
        add_grid_view(&mut m, v);
    }
    m.into_values().collect()
}

fn add_grid_view(m: &mut BTreeMap<(String, String), SceneStat>, v: &GridView) {
    let s = m
        .entry((v.dataset.clone(), v.scene.clone()))
        .or_insert_with(|| SceneStat::new(&v.dataset, &v.scene, v.metric));
    s.views += 1;
    if v.has_depth {
        let z = v.points.iter().zip(&v.valid).filter(|x| *x.1).map(|(p, _)| p[2]);
        s.add_depth(z, v.valid.len() as u64);
    }
}

/// Per-scene statistics of every view of a training-shard set, each read at the largest
/// bucket it serves (in parallel, one view in memory per thread).
pub fn shard_scene_stats(set: &TrainSet) -> Result<Vec<SceneStat>, QaError> {
    let ids: Vec<u64> = (0..set.len()).collect();
    let parts: Vec<BTreeMap<(String, String), SceneStat>> = ids
        .par_chunks(64)
        .map(|chunk| {
            let mut m = BTreeMap::new();
            for &id in chunk {
                let info = set.info(id)?;
                let Some(&short) = info.served.first() else { continue };
                add_grid_view(&mut m, &GridView::from_sample(&set.view(id, short)?)?);
            }
            Ok(m)
        })
        .collect::<Result<_, QaError>>()?;
    let mut all: BTreeMap<(String, String), SceneStat> = BTreeMap::new();
    for part in parts {
        for (k, s) in part {
            match all.get_mut(&k) {
                Some(t) => t.merge(&s),
                None => {
                    all.insert(k, s);
                }
            }
        }
    }
    Ok(all.into_values().collect())
}

fn read_json_file(path: &Path) -> Result<Vec<u8>, QaError> {
    let io = |source| QaError::Io { path: path.into(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_JSON {
        return Err(QaError::Input {
            path: path.into(),
            detail: format!("{len} bytes, more than {MAX_JSON}"),
        });
    }
    std::fs::read(path).map_err(io)
}

/// The ingest log of the view store `dir` (`None` when the store has none).
pub fn read_ingest_log(dir: &Path) -> Result<Option<IngestLog>, QaError> {
    let path = dir.join(INGEST_LOG_NAME);
    if !path.exists() {
        return Ok(None);
    }
    let bytes = read_json_file(&path)?;
    serde_json::from_slice(&bytes)
        .map(Some)
        .map_err(|e| QaError::Input { path, detail: format!("not an ingest log: {e}") })
}

/// Per-scene statistics of the view store `dir` (depth samples = pixels at the stored
/// resolution) joined with its ingest log: scenes skipped whole appear with 0 views.
pub fn store_scene_stats(dir: &Path) -> Result<Vec<SceneStat>, QaError> {
    let bad = |e: geloc_ingest::store::StoreError| QaError::Input {
        path: dir.into(),
        detail: format!("view store: {e}"),
    };
    let reader = ViewStoreReader::open(dir).map_err(bad)?;
    let meta = reader.meta();
    let log = read_ingest_log(dir)?;
    let mut names: BTreeMap<String, SceneStat> = BTreeMap::new();
    for e in reader.scenes() {
        let mut s = SceneStat::new(&meta.dataset, &e.name, meta.metric);
        s.split = e.split.clone().unwrap_or_default();
        names.insert(e.name.clone(), s);
    }
    if let Some(log) = &log {
        for (name, c) in &log.scenes {
            let s = names
                .entry(name.clone())
                .or_insert_with(|| SceneStat::new(&meta.dataset, name, meta.metric));
            if s.split.is_empty() {
                s.split = c.split.clone().unwrap_or_default();
            }
            s.scene_skipped = c.scene_skipped;
            s.skipped = c.reasons.iter().map(|(r, n)| (r.clone(), *n)).collect();
        }
    }
    let scenes: Vec<SceneStat> = names.into_values().collect();
    scenes
        .into_par_iter()
        .map(|mut s| {
            let Some(views) = reader.scene_views(&s.scene) else { return Ok(s) };
            for v in views {
                let v = v.map_err(bad)?;
                s.views += 1;
                s.metric = v.metric;
                if let Some(d) = &v.depth {
                    let z = d.data().iter().filter(|&&z| z > 0.0).map(|&z| f64::from(z));
                    s.add_depth(z, (d.width() * d.height()) as u64);
                }
            }
            Ok(s)
        })
        .collect()
}

/// One count of a labelled bin for a dataset.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct CountRow {
    /// Dataset.
    pub dataset: String,
    /// Bin label (`[0.1,0.3)`, `512x384`, ...).
    pub label: String,
    /// Count.
    pub count: u64,
}

/// Overlap bins (lower edges) of the pairs-per-overlap tables; overlap = min of both ways.
pub const OVERLAP_BINS: [f64; 6] = [0.0, 0.1, 0.3, 0.5, 0.7, 0.9];

/// Labels of [`OVERLAP_BINS`] (`[0,0.1)` ... `[0.9,1]`).
pub fn overlap_labels() -> Vec<String> {
    OVERLAP_BINS
        .iter()
        .enumerate()
        .map(|(i, lo)| match OVERLAP_BINS.get(i + 1) {
            Some(hi) => format!("[{lo},{hi})"),
            None => format!("[{lo},1]"),
        })
        .collect()
}

/// Index of the overlap bin of `o` (`None` for NaN).
pub fn overlap_bin(o: f64) -> Option<usize> {
    o.is_finite().then(|| OVERLAP_BINS.iter().rposition(|lo| o >= *lo).unwrap_or(0))
}

/// Pairs of pair-table rows per dataset and overlap bin (min of both ways; `unknown` for NaN
/// overlaps), and per dataset and bucket (a pair counts once for every bucket of its mask).
/// Every dataset gets every label (zeros included), in label order.
pub fn table_counts(rows: &[PairRow]) -> (Vec<CountRow>, Vec<CountRow>) {
    let mut labels = overlap_labels();
    labels.push("unknown".into());
    let mut ov: BTreeMap<&str, Vec<u64>> = BTreeMap::new();
    let mut bu: BTreeMap<&str, [u64; 5]> = BTreeMap::new();
    for r in rows {
        let o = ov.entry(&r.dataset).or_insert_with(|| vec![0; labels.len()]);
        o[overlap_bin(r.overlap_ab.min(r.overlap_ba)).unwrap_or(labels.len() - 1)] += 1;
        let b = bu.entry(&r.dataset).or_default();
        for (i, n) in b.iter_mut().enumerate() {
            *n += u64::from(r.buckets & (1 << i) != 0);
        }
    }
    let overlap = ov
        .into_iter()
        .flat_map(|(d, c)| {
            labels.iter().zip(c).map(move |(l, count)| CountRow {
                dataset: d.into(),
                label: l.clone(),
                count,
            })
        })
        .collect();
    let buckets = bu
        .into_iter()
        .flat_map(|(d, c)| {
            Bucket::LANDSCAPE.iter().zip(c).map(move |(b, count)| CountRow {
                dataset: d.into(),
                label: b.to_string(),
                count,
            })
        })
        .collect();
    (overlap, buckets)
}

/// Draws of an epoch plan (`geloc demo`'s `plan/epoch-N.json`: `steps[].bucket` and
/// `steps[].pairs[][0]` = dataset) per dataset and bucket, sorted.
pub fn plan_counts(path: &Path) -> Result<Vec<CountRow>, QaError> {
    let bad = |detail: String| QaError::Input { path: path.into(), detail };
    let v: serde_json::Value = serde_json::from_slice(&read_json_file(path)?)
        .map_err(|e| bad(format!("not JSON: {e}")))?;
    let steps = v["steps"].as_array().ok_or_else(|| bad("no `steps` array".into()))?;
    let mut m: BTreeMap<(String, String), u64> = BTreeMap::new();
    for (i, s) in steps.iter().enumerate() {
        let bucket = s["bucket"].as_str().ok_or_else(|| bad(format!("step {i}: no bucket")))?;
        let pairs = s["pairs"].as_array().ok_or_else(|| bad(format!("step {i}: no pairs")))?;
        for p in pairs {
            let d = p[0].as_str().ok_or_else(|| bad(format!("step {i}: a pair lacks dataset")))?;
            *m.entry((d.to_owned(), bucket.to_owned())).or_default() += 1;
        }
    }
    Ok(m.into_iter().map(|((dataset, label), count)| CountRow { dataset, label, count }).collect())
}
