//! Reconciling an interrupted run: the journal (finished scenes) against the records the
//! shard set kept, so that exactly the missing part is read and written again.

use std::path::Path;

use super::journal::JournalScene;
use super::IngestError;
use crate::store::{EncodedView, ResumePoint, StoreError};

/// Finished scenes to reuse, and how many views of the next scene are already stored.
#[derive(Debug)]
pub(crate) struct Done {
    pub scenes: Vec<JournalScene>,
    pub partial_views: u64,
}

fn mismatch(out: &Path, detail: String) -> IngestError {
    IngestError::Store(StoreError::Resume { path: out.to_path_buf(), detail })
}

/// Refuse to write into a directory that holds another run's store.
pub(crate) fn check_foreign(
    out: &Path,
    journal_config: Option<&str>,
    config: &str,
) -> Result<(), IngestError> {
    match journal_config {
        Some(h) if h != config => Err(mismatch(
            out,
            format!(
                "it holds a store built with another configuration (config_xxh3 {h}, this run \
                 {config}); delete it or choose another --out"
            ),
        )),
        None if super::has_store_files(out) => Err(mismatch(
            out,
            "it holds view-store shards but no ingest journal; delete it or choose another --out"
                .into(),
        )),
        _ => Ok(()),
    }
}

/// Scenes of the journal whose views all survived in kept shards, checked against the
/// kept scene index.
pub(crate) fn reconcile(
    out: &Path,
    names: &[&str],
    journal: Vec<JournalScene>,
    rp: &ResumePoint,
) -> Result<Done, IngestError> {
    let mut cum = 0u64;
    let mut scenes = Vec::new();
    for (k, e) in journal.into_iter().enumerate() {
        if names.get(k) != Some(&e.scene.as_str()) {
            let d = format!("journal scene {k} is {:?}, this run's is {:?}", e.scene, names.get(k));
            return Err(mismatch(out, d));
        }
        if cum + e.views > rp.records {
            break;
        }
        cum += e.views;
        scenes.push(e);
    }
    let partial_views = rp.records - cum;
    let mut want: Vec<(&str, u64)> =
        scenes.iter().filter(|s| s.views > 0).map(|s| (s.scene.as_str(), s.views)).collect();
    if partial_views > 0 {
        let Some(next) = names.get(scenes.len()) else {
            return Err(mismatch(out, "kept records beyond the last scene".into()));
        };
        want.push((next, partial_views));
    }
    let have: Vec<(&str, u64)> = rp.scenes.iter().map(|s| (s.name.as_str(), s.views)).collect();
    if want != have {
        let d = format!("kept shards hold scenes {have:?}, the journal implies {want:?}");
        return Err(mismatch(out, d));
    }
    Ok(Done { scenes, partial_views })
}

/// Checks that `v`, the `n`-th view of the partially stored scene as read again (the last
/// one the resumed run drops), is the last view the kept shards hold.
pub(crate) fn check_last_kept(
    out: &Path,
    v: &EncodedView,
    last: Option<&(String, String)>,
) -> Result<(), IngestError> {
    if last != Some(&(v.scene.clone(), v.frame_id.clone())) {
        let d = format!(
            "the last stored view is {last:?}, the input's is ({}, {})",
            v.scene, v.frame_id
        );
        return Err(mismatch(out, d));
    }
    Ok(())
}

/// The error of a partially stored scene that now delivers fewer views than are stored
/// (`missing` of them not delivered, `got` delivered).
pub(crate) fn fewer_views(out: &Path, missing: u64, got: u64) -> IngestError {
    let d = format!("{} views of the scene are stored but it now has {got}", missing + got);
    mismatch(out, d)
}
