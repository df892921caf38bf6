//! The checker over a training-shard set (`geloc_train::TrainSet`): which pairs (a pair list,
//! pair-table rows or consecutive views), at which bucket, and the `table_mismatch` rules of
//! pair-table rows. Pairs are checked in parallel, each loading only its two views, so memory
//! does not grow with the number of pairs; results are sorted by (view_a, view_b).
//!
//! A pair-table row's views are `geloc_train::pair_table::row_key` (as `geloc build` resolves
//! them). A row (`geloc_pairs_v1`) is flagged [`Flag::TableMismatch`] when
//! * a view of the row is not in the shards (the row is kept, geometry not checked);
//! * the shards serve none of the row's buckets for both views (checked at the largest bucket
//!   both serve, if any);
//! * both delivered views show at least `min_table_coverage` of their stored image (a bucket
//!   crop changes overlaps) and a recorded overlap differs from the recomputed one
//!   ([`PairCheck::corr_overlap_ab`], the miner's definition) by more than
//!   `max_table_overlap_diff` (swapped views, a table from other data).

use std::path::PathBuf;

use geloc_core::Bucket;
use geloc_pairs::table::PairRow;
use geloc_train::pair_table::row_key;
use geloc_train::{TrainSet, ViewInfo};
use rayon::prelude::*;

use crate::check::{check_pair, Flag, PairCheck, TableEntry};
use crate::config::QaConfig;
use crate::{GridView, QaError};

/// One pair to check.
#[derive(Debug, Clone, PartialEq)]
pub enum PairRequest {
    /// Two view keys `dataset/scene/frame` (a pair list or consecutive views); a key missing
    /// from the shards is an error.
    Keys {
        /// Key of view a.
        view_a: String,
        /// Key of view b.
        view_b: String,
    },
    /// A pair-table row, checked against the table (see the module docs).
    Table(PairRow),
}

/// Why a pair was not checked or was flagged `table_mismatch` (for the terminal summary).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Note {
    /// Key of view a.
    pub view_a: String,
    /// Key of view b.
    pub view_b: String,
    /// What happened.
    pub reason: String,
}

/// The result of [`check_shard_pairs`].
#[derive(Debug, Clone, Default)]
pub struct ShardRun {
    /// One row per checked (or table-mismatched) pair, sorted by (view_a, view_b).
    pub checks: Vec<PairCheck>,
    /// Pairs of a pair list skipped (no common bucket), sorted.
    pub skipped: Vec<Note>,
    /// Reasons of the structural `table_mismatch` flags, sorted.
    pub mismatches: Vec<Note>,
}

/// The requests of pair-table files (rows in table order, files in the order given).
pub fn table_requests(paths: &[PathBuf]) -> Result<Vec<PairRequest>, QaError> {
    let mut out = Vec::new();
    for p in paths {
        let rows = geloc_pairs::table::read_table(p)
            .map_err(|e| QaError::Parquet { path: p.clone(), detail: e.to_string() })?;
        out.extend(rows.into_iter().map(PairRequest::Table));
    }
    Ok(out)
}

/// The requests of a pair list.
pub fn key_requests(pairs: Vec<(String, String)>) -> Vec<PairRequest> {
    pairs.into_iter().map(|(view_a, view_b)| PairRequest::Keys { view_a, view_b }).collect()
}

/// Consecutive views (record order) of each scene of `set`.
pub fn consecutive_requests(set: &TrainSet) -> Result<Vec<PairRequest>, QaError> {
    let mut out = Vec::new();
    for (a, b) in crate::inputs::consecutive_pairs(set)? {
        out.push(PairRequest::Keys { view_a: set.info(a)?.key, view_b: set.info(b)?.key });
    }
    Ok(out)
}

/// Whether `path` is a parquet file (magic `PAR1`), as opposed to a text pair list.
pub fn is_parquet(path: &std::path::Path) -> Result<bool, QaError> {
    use std::io::Read;
    let mut f =
        std::fs::File::open(path).map_err(|source| QaError::Io { path: path.into(), source })?;
    let mut magic = [0u8; 4];
    let n = f.read(&mut magic).map_err(|source| QaError::Io { path: path.into(), source })?;
    Ok(n == 4 && &magic == b"PAR1")
}

/// Short sides of the buckets in a pair-table bucket mask (bit i = `Bucket::LANDSCAPE[i]`).
pub fn mask_sides(mask: u8) -> Vec<usize> {
    Bucket::LANDSCAPE
        .iter()
        .enumerate()
        .filter(|(i, _)| mask & (1 << i) != 0)
        .map(|(_, b)| b.short_side())
        .collect()
}

/// Fraction of its stored (view-store) image that view `info` shows at bucket `short`: the
/// delivered crop's area in source pixels over the source area (1 when nothing is cropped).
pub fn coverage(info: &ViewInfo, short: usize) -> Result<f64, QaError> {
    let crop = info.crop(short)?;
    let m = &info.meta;
    let src = (m.source_size[0] * m.source_size[1]) as f64;
    if !(m.scale > 0.0) || src <= 0.0 {
        return Ok(0.0);
    }
    let shown = (crop.width * crop.height) as f64 / (m.scale * m.scale);
    Ok((shown / src).min(1.0))
}

fn common(a: &ViewInfo, b: &ViewInfo) -> Vec<usize> {
    a.served.iter().copied().filter(|s| b.served.contains(s)).collect()
}

fn check_at(
    set: &TrainSet,
    (ia, ib): (&ViewInfo, &ViewInfo),
    short: usize,
    table: Option<TableEntry>,
    cfg: &QaConfig,
) -> Result<PairCheck, QaError> {
    let va = GridView::from_sample(&set.view(ia.id, short)?)?;
    let vb = GridView::from_sample(&set.view(ib.id, short)?)?;
    check_pair(&va, &vb, u32::try_from(short).unwrap_or(0), table, cfg)
}

enum Outcome {
    Checked(Box<PairCheck>, Option<Note>),
    Skipped(Note),
}

fn run_one(
    set: &TrainSet,
    req: &PairRequest,
    bucket: Option<usize>,
    cfg: &QaConfig,
) -> Result<Outcome, QaError> {
    match req {
        PairRequest::Keys { view_a, view_b } => {
            let (ia, ib) = (set.info(set.id_of(view_a)?)?, set.info(set.id_of(view_b)?)?);
            let Some(short) = bucket.or_else(|| common(&ia, &ib).into_iter().max()) else {
                let reason = "no bucket served by both views".to_owned();
                return Ok(Outcome::Skipped(Note {
                    view_a: view_a.clone(),
                    view_b: view_b.clone(),
                    reason,
                }));
            };
            Ok(Outcome::Checked(Box::new(check_at(set, (&ia, &ib), short, None, cfg)?), None))
        }
        PairRequest::Table(row) => {
            let ka = row_key(&row.dataset, &row.scene, &row.view_a);
            let kb = row_key(&row.dataset, &row.scene, &row.view_b);
            let note = |reason: String| Note { view_a: ka.clone(), view_b: kb.clone(), reason };
            let mismatch = Flag::TableMismatch.bit();
            let (Some(a), Some(b)) = (set.find(&ka), set.find(&kb)) else {
                let missing: Vec<&str> = [(&ka, set.find(&ka)), (&kb, set.find(&kb))]
                    .into_iter()
                    .filter(|(_, id)| id.is_none())
                    .map(|(k, _)| k.as_str())
                    .collect();
                let c = PairCheck::unchecked(&row.dataset, &row.scene, &ka, &kb, mismatch);
                let n = note(format!("not in the shards: {}", missing.join(", ")));
                return Ok(Outcome::Checked(Box::new(c), Some(n)));
            };
            let (ia, ib) = (set.info(a)?, set.info(b)?);
            let both = common(&ia, &ib);
            let wanted = mask_sides(row.buckets);
            let in_table = both.iter().copied().filter(|s| wanted.contains(s)).max();
            let (short, bucket_note) = match (bucket, in_table, both.iter().copied().max()) {
                (Some(s), _, _) => (s, None),
                (None, Some(s), _) => (s, None),
                (None, None, Some(s)) => (
                    s,
                    Some(format!(
                        "the table's buckets {wanted:?} are not served by both views \
                         (shards serve {both:?})"
                    )),
                ),
                (None, None, None) => {
                    let c = PairCheck::unchecked(&row.dataset, &row.scene, &ka, &kb, mismatch);
                    let n = note("no bucket served by both views".into());
                    return Ok(Outcome::Checked(Box::new(c), Some(n)));
                }
            };
            let min_cov = cfg.thresholds.min_table_coverage;
            let comparable = coverage(&ia, short)? >= min_cov && coverage(&ib, short)? >= min_cov;
            let entry = comparable
                .then_some(TableEntry { overlap_ab: row.overlap_ab, overlap_ba: row.overlap_ba });
            let mut c = check_at(set, (&ia, &ib), short, entry, cfg)?;
            let mut n = None;
            if let Some(reason) = bucket_note {
                c.flags |= mismatch;
                n = Some(note(reason));
            } else if c.has(Flag::TableMismatch) {
                n = Some(note(format!(
                    "recorded overlaps {:.3} / {:.3}, recomputed {:.3} / {:.3} at 512x{short}",
                    row.overlap_ab, row.overlap_ba, c.corr_overlap_ab, c.corr_overlap_ba
                )));
            }
            Ok(Outcome::Checked(Box::new(c), n))
        }
    }
}

/// Check `requests` against `set`, at bucket short side `bucket` when given (otherwise the
/// largest bucket both views serve, restricted to a table row's buckets when it has any).
pub fn check_shard_pairs(
    set: &TrainSet,
    requests: &[PairRequest],
    bucket: Option<usize>,
    cfg: &QaConfig,
) -> Result<ShardRun, QaError> {
    let outcomes: Vec<Outcome> =
        requests.par_iter().map(|r| run_one(set, r, bucket, cfg)).collect::<Result<_, _>>()?;
    let mut run = ShardRun::default();
    for o in outcomes {
        match o {
            Outcome::Checked(c, note) => {
                run.checks.push(*c);
                run.mismatches.extend(note);
            }
            Outcome::Skipped(n) => run.skipped.push(n),
        }
    }
    run.checks.sort_by(|a, b| (&a.view_a, &a.view_b).cmp(&(&b.view_a, &b.view_b)));
    run.skipped.sort();
    run.mismatches.sort();
    Ok(run)
}

/// A delivered view with its RGB (`height x width x 3`).
pub type ViewWithRgb = (GridView, Vec<u8>);

/// Views `view_a` and `view_b` delivered at bucket `short`, with their RGB (for the report's
/// gallery); `None` when a view is missing or does not serve the bucket.
pub fn load_pair(
    set: &TrainSet,
    view_a: &str,
    view_b: &str,
    short: usize,
) -> Result<Option<[ViewWithRgb; 2]>, QaError> {
    let (Some(a), Some(b)) = (set.find(view_a), set.find(view_b)) else { return Ok(None) };
    let (ia, ib) = (set.info(a)?, set.info(b)?);
    if !ia.served.contains(&short) || !ib.served.contains(&short) {
        return Ok(None);
    }
    let (sa, sb) = (set.view(a, short)?, set.view(b, short)?);
    Ok(Some([(GridView::from_sample(&sa)?, sa.rgb), (GridView::from_sample(&sb)?, sb.rgb)]))
}
