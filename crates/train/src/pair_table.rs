//! [`PairSource`] over geloc-pairs parquet pair tables (`geloc_pairs::table`), streamed scene
//! by scene ([`TableScenes`]).
//!
//! A row's views are keyed `dataset/scene/view_a` and `dataset/scene/view_b` (the view store
//! key); a view id that already starts with `dataset/scene/` is used as it is. The row's
//! `buckets` mask (bit i = `Bucket::LANDSCAPE[i]`, 384 ... 160) gives the short sides served.
//!
//! Streaming: a table is sorted by (dataset, split, scene, ...), so it is a few *runs* of rows
//! whose scene key `dataset/scene` never decreases (one per dataset and split). A first pass
//! over every table finds the runs (a few numbers each); the second pass reads every run with
//! its own cursor and merges them by scene key, handing the builder one scene's pairs at a
//! time. Memory: one row per run, plus the scene being handed out. A table of more than
//! [`MAX_RUNS`] runs (not written by geloc) is read into memory and grouped instead.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use geloc_pairs::table::{PairRow, TableRows};

use crate::layout::mask_sides;
use crate::source::{PairEntry, PairSource, SceneIter, ScenePairs};
use crate::TrainError;

/// Most runs of non-decreasing scene keys a table may have to be streamed.
pub const MAX_RUNS: usize = 64;

/// Pair tables (one or more parquet files).
#[derive(Debug, Clone)]
pub struct TablePairs {
    /// The files, read in this order.
    pub paths: Vec<PathBuf>,
}

impl TablePairs {
    /// Pair tables at `paths`.
    pub fn new(paths: &[impl AsRef<Path>]) -> Self {
        Self { paths: paths.iter().map(|p| p.as_ref().to_path_buf()).collect() }
    }
}

/// The view key of a table's view id.
pub fn row_key(dataset: &str, scene: &str, view: &str) -> String {
    let prefix = format!("{dataset}/{scene}/");
    if view.starts_with(&prefix) {
        view.to_owned()
    } else {
        format!("{prefix}{view}")
    }
}

fn source_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Source { key: path.display().to_string(), detail: e.to_string() }
}

fn entry(r: &PairRow) -> PairEntry {
    PairEntry {
        a: row_key(&r.dataset, &r.scene, &r.view_a),
        b: row_key(&r.dataset, &r.scene, &r.view_b),
        short_sides: mask_sides(u16::from(r.buckets)),
    }
}

fn scene_key(r: &PairRow) -> String {
    format!("{}/{}", r.dataset, r.scene)
}

impl PairSource for TablePairs {
    fn pairs(&self) -> Result<Vec<PairEntry>, TrainError> {
        let mut out = Vec::new();
        for p in &self.paths {
            let rows = geloc_pairs::table::read_table(p).map_err(|e| source_err(p, e))?;
            out.extend(rows.iter().map(entry));
        }
        Ok(out)
    }

    fn scenes(&self) -> Result<SceneIter<'_>, TrainError> {
        Ok(Box::new(TableScenes::open(&self.paths)?))
    }
}

/// Rows of one run: `len` rows of `path` from row `start` on, or rows held in memory (a
/// table with too many runs), each with its scene key.
enum Cursor {
    File { path: PathBuf, rows: TableRows, left: u64 },
    Memory(std::vec::IntoIter<(String, PairEntry)>),
}

impl Cursor {
    fn next(&mut self) -> Result<Option<(String, PairEntry)>, TrainError> {
        match self {
            Cursor::File { path, rows, left } => {
                if *left == 0 {
                    return Ok(None);
                }
                *left -= 1;
                match rows.next() {
                    Some(Ok(r)) => Ok(Some((scene_key(&r), entry(&r)))),
                    Some(Err(e)) => Err(source_err(path, e)),
                    None => Err(source_err(path, "table ended inside a run (changed while read?)")),
                }
            }
            Cursor::Memory(it) => Ok(it.next()),
        }
    }
}

/// The pairs of several tables, scene by scene in key order (see the module docs).
pub struct TableScenes {
    cursors: Vec<Cursor>,
    heads: Vec<Option<(String, PairEntry)>>,
    last: Option<String>,
}

impl std::fmt::Debug for TableScenes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableScenes")
            .field("runs", &self.cursors.len())
            .field("last", &self.last)
            .finish()
    }
}

/// (first row, row count) of every run of non-decreasing scene keys of `path`, or `None`
/// when there are more than [`MAX_RUNS`].
fn find_runs(path: &Path) -> Result<Option<Vec<(u64, u64)>>, TrainError> {
    let mut runs: Vec<(u64, u64)> = Vec::new();
    let mut prev: Option<String> = None;
    let rows = TableRows::open(path).map_err(|e| source_err(path, e))?;
    for (i, r) in rows.enumerate() {
        let r = r.map_err(|e| source_err(path, e))?;
        let key = scene_key(&r);
        match runs.last_mut() {
            Some(run) if prev.as_deref().is_some_and(|p| p <= key.as_str()) => run.1 += 1,
            _ => {
                if runs.len() == MAX_RUNS {
                    return Ok(None);
                }
                runs.push((i as u64, 1));
            }
        }
        prev = Some(key);
    }
    Ok(Some(runs))
}

impl TableScenes {
    /// Open the tables at `paths` (reading each once to find its runs).
    pub fn open(paths: &[PathBuf]) -> Result<Self, TrainError> {
        let mut cursors = Vec::new();
        for path in paths {
            match find_runs(path)? {
                Some(runs) => {
                    for (start, len) in runs {
                        let mut rows = TableRows::open(path).map_err(|e| source_err(path, e))?;
                        for _ in 0..start {
                            rows.next().transpose().map_err(|e| source_err(path, e))?;
                        }
                        cursors.push(Cursor::File { path: path.clone(), rows, left: len });
                    }
                }
                None => {
                    let rows =
                        geloc_pairs::table::read_table(path).map_err(|e| source_err(path, e))?;
                    let mut v: Vec<(String, PairEntry)> =
                        rows.iter().map(|r| (scene_key(r), entry(r))).collect();
                    v.sort_by(|a, b| a.0.cmp(&b.0));
                    cursors.push(Cursor::Memory(v.into_iter()));
                }
            }
        }
        let mut heads = Vec::with_capacity(cursors.len());
        for c in &mut cursors {
            heads.push(c.next()?);
        }
        Ok(Self { cursors, heads, last: None })
    }

    /// Number of runs being merged.
    pub fn runs(&self) -> usize {
        self.cursors.len()
    }

    /// Rows read ahead and held between scenes (at most one per run).
    pub fn held_rows(&self) -> usize {
        self.heads.iter().filter(|h| h.is_some()).count()
    }

    fn next_scene(&mut self) -> Result<Option<ScenePairs>, TrainError> {
        let Some(scene) = self.heads.iter().flatten().map(|(k, _)| k).min().cloned() else {
            return Ok(None);
        };
        let mut pairs = Vec::new();
        for (head, cursor) in self.heads.iter_mut().zip(&mut self.cursors) {
            while head.as_ref().is_some_and(|(k, _)| *k == scene) {
                if let Some((_, p)) = head.take() {
                    pairs.push(p);
                }
                *head = cursor.next()?;
            }
        }
        if self.last.as_ref().is_some_and(|l| *l >= scene) {
            // Cannot happen for runs found by `find_runs`; guards a table changed meanwhile.
            return Err(TrainError::Option(format!("pair tables: scene '{scene}' out of order")));
        }
        self.last = Some(scene.clone());
        Ok(Some(ScenePairs { scene, pairs }))
    }
}

impl Iterator for TableScenes {
    type Item = Result<ScenePairs, TrainError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_scene().transpose()
    }
}

/// The pairs of `scenes` (already grouped) as a map, for tests and small inputs.
pub fn collect_scenes(
    scenes: impl Iterator<Item = Result<ScenePairs, TrainError>>,
) -> Result<BTreeMap<String, Vec<PairEntry>>, TrainError> {
    let mut out = BTreeMap::new();
    for s in scenes {
        let s = s?;
        out.insert(s.scene, s.pairs);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use geloc_pairs::table::write_table;

    #[test]
    fn keys_of_rows() {
        assert_eq!(row_key("co3d", "apple/1", "000012"), "co3d/apple/1/000012");
        assert_eq!(row_key("co3d", "apple/1", "co3d/apple/1/000012"), "co3d/apple/1/000012");
    }

    fn row(dataset: &str, split: &str, scene: &str, a: u32, b: u32, buckets: u8) -> PairRow {
        PairRow {
            dataset: dataset.into(),
            split: split.into(),
            scene: scene.into(),
            view_a: format!("{a:06}"),
            view_b: format!("{b:06}"),
            overlap_ab: 0.5,
            overlap_ba: 0.5,
            corr_ab: 10,
            corr_ba: 10,
            buckets,
            source: "mined".into(),
            rotation_deg: f64::NAN,
            baseline: f64::NAN,
            score: f64::NAN,
        }
    }

    /// Two tables, two datasets, two splits whose scenes interleave: the stream hands out
    /// every scene once, in key order, with exactly the pairs the whole tables hold for it,
    /// and never holds more than one row per run between scenes.
    #[test]
    fn scenes_stream_in_key_order_one_scene_at_a_time() {
        let t = tempfile::tempdir().unwrap();
        let mut a = Vec::new();
        let mut b = Vec::new();
        for s in 0..40u32 {
            let split = if s % 3 == 0 { "val" } else { "train" };
            for v in 0..3 {
                a.push(row("co3d", split, &format!("sc{s:03}"), v, v + 1, 0b11));
                b.push(row("arkit", split, &format!("sc{s:03}"), v, v + 2, 0b1));
            }
        }
        // The mined and the imported table of one scene are merged into one scene.
        b.push(row("co3d", "train", "sc001", 7, 9, 0b100));
        let (pa, pb) = (t.path().join("a.parquet"), t.path().join("b.parquet"));
        write_table(&pa, &mut a.clone()).unwrap();
        write_table(&pb, &mut b.clone()).unwrap();
        let src = TablePairs::new(&[&pa, &pb]);

        let mut stream = TableScenes::open(&src.paths).unwrap();
        // a: co3d train, co3d val; b: arkit train, then arkit val continued by co3d (its
        // scene keys keep increasing).
        assert_eq!(stream.runs(), 4);
        let mut seen = Vec::new();
        while let Some(s) = stream.next() {
            let s = s.unwrap();
            assert!(stream.held_rows() <= stream.runs(), "rows beyond one per run are held");
            for p in &s.pairs {
                assert!(p.a.starts_with(&format!("{}/", s.scene)), "{} in {}", p.a, s.scene);
            }
            seen.push(s);
        }
        let keys: Vec<&str> = seen.iter().map(|s| s.scene.as_str()).collect();
        let mut sorted = keys.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(keys, sorted, "scenes once each, in key order");
        assert_eq!(keys.len(), 80);
        // Same pairs per scene as grouping everything in memory.
        let mut want =
            collect_scenes(crate::source::group_by_scene(src.pairs().unwrap()).unwrap()).unwrap();
        let mut got = collect_scenes(seen.into_iter().map(Ok)).unwrap();
        for v in want.values_mut().chain(got.values_mut()) {
            v.sort_by(|x, y| (&x.a, &x.b).cmp(&(&y.a, &y.b)));
        }
        assert_eq!(got, want);
        assert_eq!(got["co3d/sc001"].len(), 4);
    }

    #[test]
    fn unsorted_input_falls_back_to_memory() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("many-runs.parquet");
        // Splits named so that every scene is its own run: more than MAX_RUNS runs.
        let mut rows: Vec<PairRow> = (0..(MAX_RUNS as u32 + 5))
            .map(|i| row("co3d", &format!("split{i:04}"), &format!("s{:03}", 999 - i), 0, 1, 1))
            .collect();
        write_table(&p, &mut rows).unwrap();
        let s = TableScenes::open(std::slice::from_ref(&p)).unwrap();
        assert_eq!(s.runs(), 1, "one in-memory run");
        let keys: Vec<String> = s.map(|x| x.unwrap().scene).collect();
        assert_eq!(keys.len(), MAX_RUNS + 5);
        assert!(keys.windows(2).all(|w| w[0] < w[1]));
    }
}
