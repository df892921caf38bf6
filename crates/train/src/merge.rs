//! Merging the training-shard sets of `geloc build --partition i/N` runs into the set a
//! single build writes (`geloc merge build`).
//!
//! A build writes scenes in bytewise order of their scene key `dataset/scene` and the views
//! of a scene in key order; a partition writes the same records for its scenes only. So the
//! merge finds each input's scene runs (consecutive records with the same scene key), sorts
//! all runs by scene key and copies their stored bytes through a shard-set writer with the
//! build's options: the shards roll over at the same records and the files and manifest are
//! byte-identical to a single build's. A rerun keeps the completed shards.

use std::path::{Path, PathBuf};

use geloc_core::Partition;
use geloc_shard::merge::{concat_runs, Run};
use geloc_shard::{Manifest, ReadOptions, SetOptions, ShardSet, MANIFEST_NAME};

use crate::source::scene_of;
use crate::TrainError;

/// One run of records of one scene in one input.
#[derive(Debug, Clone, PartialEq, Eq)]
struct SceneRun {
    scene: String,
    input: usize,
    first: u64,
    end: u64,
}

fn merr(path: &Path, detail: String) -> TrainError {
    TrainError::Merge { path: path.to_path_buf(), detail }
}

/// The scene runs of one set, checked to be in build order.
fn scene_runs(
    set: &ShardSet,
    input: usize,
    dir: &Path,
    part: Partition,
) -> Result<Vec<SceneRun>, TrainError> {
    let mut runs: Vec<SceneRun> = Vec::new();
    let mut last_key: Option<String> = None;
    let mut global = 0u64;
    for shard in set.shards() {
        for id in 0..shard.len() {
            let key = shard.key(id)?;
            let scene = scene_of(key)?;
            match runs.last_mut() {
                Some(r) if r.scene == scene => {
                    if last_key.as_deref().is_some_and(|k| k >= key) {
                        return Err(merr(dir, format!("record '{key}' is out of key order")));
                    }
                    r.end = global + 1;
                }
                prev => {
                    if prev.is_some_and(|r| r.scene.as_str() >= scene) {
                        return Err(merr(dir, format!("scene '{scene}' is out of order or split")));
                    }
                    if !part.contains_key(scene) {
                        return Err(merr(
                            dir,
                            format!("scene '{scene}' is not in partition {part}"),
                        ));
                    }
                    let r =
                        SceneRun { scene: scene.to_owned(), input, first: global, end: global + 1 };
                    runs.push(r);
                }
            }
            last_key = Some(key.to_owned());
            global += 1;
        }
    }
    Ok(runs)
}

/// Merge the training-shard sets in `parts` (directories, each with the partition it was
/// built as, used to check that its scenes belong to it) into `out`, writing with `set`
/// (the build's prefix and target shard size: pass the same options as `geloc build`).
/// Scenes must not appear in two inputs. Returns the manifest.
pub fn merge_sets(
    parts: &[(PathBuf, Partition)],
    out: &Path,
    set: SetOptions,
) -> Result<Manifest, TrainError> {
    let out_abs = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    let mut sets = Vec::with_capacity(parts.len());
    for (dir, _) in parts {
        if std::path::absolute(dir).ok().as_deref() == Some(out_abs.as_path()) {
            return Err(merr(out, "the output directory is one of the inputs".into()));
        }
        sets.push(ShardSet::open(dir.join(MANIFEST_NAME), ReadOptions::default())?);
    }
    let Some(first) = sets.first() else {
        return Err(merr(out, "no training-shard sets given".into()));
    };
    let schema = first.schema().clone();
    let mut runs = Vec::new();
    for (i, ((dir, part), s)) in parts.iter().zip(&sets).enumerate() {
        if s.schema() != &schema {
            let d = format!("schema {:?} differs from the first input's", s.schema().name);
            return Err(merr(dir, d));
        }
        runs.extend(scene_runs(s, i, dir, *part)?);
    }
    runs.sort_by(|a, b| a.scene.cmp(&b.scene));
    if let Some(w) = runs.windows(2).find(|w| w[0].scene == w[1].scene) {
        let d = format!("scene '{}' is also in {}", w[1].scene, parts[w[0].input].0.display());
        return Err(merr(&parts[w[1].input].0, d));
    }
    let copy: Vec<Run<'_>> =
        runs.iter().map(|r| Run::new(&sets[r.input], r.first..r.end)).collect();
    Ok(concat_runs(out, &schema, set, &copy)?)
}
