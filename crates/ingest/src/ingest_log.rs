//! The machine-readable ingest log (`<store>/ingest_log.json`): every skipped frame and
//! scene with its reason and file, sorted, plus per-dataset, per-reason and per-scene counts.
//! Deterministic: paths are relative to the dataset root when under it, entries sorted.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::adapter::{AdapterError, Skip};
use crate::store::writer::relative_source;

/// File name of the log inside the store directory.
pub const INGEST_LOG_NAME: &str = "ingest_log.json";
/// The log's `format` value.
pub const INGEST_LOG_FORMAT: &str = "geloc-ingest-log";

/// Whether a log entry is one frame or a whole scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SkipKind {
    /// A whole scene (the adapter returned an error).
    Scene,
    /// One frame.
    Frame,
}

/// One skipped frame or scene.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkipEntry {
    /// Scene id.
    pub scene: String,
    /// Frame id (`None` for scene entries and scene-level frame problems).
    pub frame_id: Option<String>,
    /// Frame or scene.
    pub kind: SkipKind,
    /// Machine-readable reason (`missing_image`, `invalid_pose`, `scene_missing`, ...).
    pub reason: String,
    /// The file at fault (relative to the dataset root when under it).
    pub file: String,
    /// Human-readable detail.
    pub detail: String,
}

impl SkipEntry {
    /// From an adapter's frame skip.
    pub fn from_skip(s: &Skip, root: &Path) -> Self {
        SkipEntry {
            scene: s.scene.clone(),
            frame_id: s.frame_id.clone(),
            kind: SkipKind::Frame,
            reason: s.reason.to_owned(),
            file: relative_source(&s.path, root),
            detail: s.detail.clone(),
        }
    }

    /// From an adapter error that made a scene unusable.
    pub fn from_scene_error(scene: &str, e: &AdapterError, root: &Path) -> Self {
        let (reason, path) = match e {
            AdapterError::Incompatible { root, .. } => ("scene_incompatible", Some(root.clone())),
            AdapterError::Missing { path, .. } => ("scene_missing_file", Some(path.clone())),
            AdapterError::Format(f) => ("scene_bad_file", Some(f.path.clone())),
            AdapterError::Core { path, .. } => ("scene_invalid_values", Some(path.clone())),
            AdapterError::Io { path, .. } => ("scene_io", Some(path.clone())),
            AdapterError::Duplicate(_) => ("scene_adapter", None),
        };
        SkipEntry {
            scene: scene.to_owned(),
            frame_id: None,
            kind: SkipKind::Scene,
            reason: reason.to_owned(),
            file: path.map(|p| relative_source(&p, root)).unwrap_or_default(),
            detail: e.to_string(),
        }
    }
}

/// Per-scene counts.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneCounts {
    /// Split from the manifest, if any.
    pub split: Option<String>,
    /// Views written.
    pub views: u64,
    /// Frames skipped.
    pub skipped_frames: u64,
    /// Whether the whole scene was skipped.
    pub scene_skipped: bool,
    /// Skips by reason.
    pub reasons: BTreeMap<String, u64>,
}

/// Per-dataset totals.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetCounts {
    /// Scenes the adapter listed.
    pub scenes_listed: u64,
    /// Scenes selected (filters and manifest applied).
    pub scenes_selected: u64,
    /// Scenes with at least one view written.
    pub scenes_written: u64,
    /// Scenes skipped whole.
    pub scenes_skipped: u64,
    /// Views written.
    pub views: u64,
    /// Frames skipped.
    pub skipped_frames: u64,
    /// Skips (frames and scenes) by reason.
    pub reasons: BTreeMap<String, u64>,
}

/// The whole log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IngestLog {
    /// Always [`INGEST_LOG_FORMAT`].
    pub format: String,
    /// Log version (1).
    pub version: u32,
    /// Per-dataset counts (one key per store).
    pub datasets: BTreeMap<String, DatasetCounts>,
    /// Per-scene counts, keyed by scene id.
    pub scenes: BTreeMap<String, SceneCounts>,
    /// Every skip, sorted by (scene, frame, kind, reason, file).
    pub skips: Vec<SkipEntry>,
    /// Set when `--strict` stopped the run at this skip (nothing was committed).
    pub stopped_at: Option<SkipEntry>,
}

impl IngestLog {
    /// An empty log for `dataset`.
    pub fn new(dataset: &str, scenes_listed: u64, scenes_selected: u64) -> Self {
        let mut datasets = BTreeMap::new();
        datasets.insert(
            dataset.to_owned(),
            DatasetCounts { scenes_listed, scenes_selected, ..DatasetCounts::default() },
        );
        IngestLog {
            format: INGEST_LOG_FORMAT.to_owned(),
            version: 1,
            datasets,
            scenes: BTreeMap::new(),
            skips: Vec::new(),
            stopped_at: None,
        }
    }

    /// Record one scene's outcome.
    pub fn add_scene(
        &mut self,
        dataset: &str,
        scene: &str,
        split: Option<String>,
        views: u64,
        skips: &[SkipEntry],
    ) {
        let d = self.datasets.entry(dataset.to_owned()).or_default();
        let s = self.scenes.entry(scene.to_owned()).or_default();
        s.split = split;
        s.views += views;
        d.views += views;
        if views > 0 {
            d.scenes_written += 1;
        }
        for e in skips {
            *s.reasons.entry(e.reason.clone()).or_default() += 1;
            *d.reasons.entry(e.reason.clone()).or_default() += 1;
            match e.kind {
                SkipKind::Frame => {
                    s.skipped_frames += 1;
                    d.skipped_frames += 1;
                }
                SkipKind::Scene => {
                    s.scene_skipped = true;
                    d.scenes_skipped += 1;
                }
            }
            self.skips.push(e.clone());
        }
    }

    /// Sort the entries (call before writing).
    pub fn sort(&mut self) {
        self.skips.sort();
    }

    /// Totals of `dataset`.
    pub fn counts(&self, dataset: &str) -> Option<&DatasetCounts> {
        self.datasets.get(dataset)
    }

    /// Pretty JSON with a trailing newline.
    pub fn to_json(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec_pretty(self).unwrap_or_default();
        v.push(b'\n');
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_sorting() {
        let root = Path::new("/data/re");
        let skip = |scene: &str, f: &str, reason: &'static str| {
            SkipEntry::from_skip(
                &Skip {
                    scene: scene.into(),
                    frame_id: Some(f.into()),
                    path: root.join(scene).join(f),
                    reason,
                    detail: "d".into(),
                },
                root,
            )
        };
        let mut log = IngestLog::new("ds", 3, 2);
        log.add_scene("ds", "b", None, 4, &[skip("b", "2", "missing_image")]);
        let err = AdapterError::Missing { path: root.join("a/cam.txt"), what: "camera file" };
        let a = [SkipEntry::from_scene_error("a", &err, root), skip("a", "1", "bad_image")];
        log.add_scene("ds", "a", Some("val".into()), 0, &a);
        log.sort();
        let c = log.counts("ds").unwrap();
        assert_eq!((c.views, c.skipped_frames, c.scenes_skipped, c.scenes_written), (4, 2, 1, 1));
        assert_eq!(c.reasons.get("scene_missing_file"), Some(&1));
        assert_eq!(log.skips[0].scene, "a");
        assert_eq!(log.skips[0].kind, SkipKind::Scene, "frame None sorts first");
        assert_eq!(log.skips[0].file, "a/cam.txt");
        assert_eq!(log.skips[2].file, "b/2");
        assert!(log.scenes["a"].scene_skipped);
        let back: IngestLog = serde_json::from_slice(&log.to_json()).unwrap();
        assert_eq!(back, log);
    }
}
