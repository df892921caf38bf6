//! The resume journal (`<store>/ingest_journal.jsonl`): a header line with the run's
//! configuration hash, then one line per finished scene (views written, skips), appended
//! and flushed after the scene's records were pushed. After a crash the journal says which
//! scenes finished and with which skips; the shard set says which records survived.
//! A torn last line is ignored.
//!
//! Durability (group commit): lines are handed to the kernel at once (a killed process loses
//! none) but fsynced only by [`Journal::sync`], which ingest calls before every push that
//! finishes a shard and before the store is committed. That is all a resume needs: it keeps
//! only finished shards, and a scene whose records all lie in them had its line appended
//! before the push that finished the last of those shards, so that line was synced first. A
//! scene with records on both sides of the kept shards is recognised as partial from the
//! records (as after a kill); lines of scenes entirely in the unfinished shard may be lost
//! with that shard, and those scenes are read again. One fsync
//! per shard instead of one per scene keeps the writing thread from waiting on the disk for
//! every scene (datasets such as RealEstate10K have tens of thousands of small scenes).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::ingest_log::SkipEntry;
use crate::store::writer::write_atomic;
use crate::store::StoreError;

/// File name of the journal inside the store directory.
pub const JOURNAL_NAME: &str = "ingest_journal.jsonl";
/// Largest journal read back, in bytes.
pub const MAX_JOURNAL_BYTES: u64 = 1 << 32;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    journal: String,
    config_xxh3: String,
}

/// One finished scene.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JournalScene {
    /// Scene id.
    pub scene: String,
    /// Views written.
    pub views: u64,
    /// Its skips (sorted).
    pub skips: Vec<SkipEntry>,
}

/// An open journal, appending.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
    fsync: bool,
    /// Lines appended since the last [`Journal::sync`].
    unsynced: bool,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io { path: path.to_path_buf(), source }
}

/// Read a journal: `None` if absent, else its configuration hash and finished scenes.
pub fn read_journal(path: &Path) -> Result<Option<(String, Vec<JournalScene>)>, StoreError> {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(StoreError::Io { path: path.to_path_buf(), source: e }),
    };
    let bad = |detail: String| StoreError::Resume { path: path.to_path_buf(), detail };
    if meta.len() > MAX_JOURNAL_BYTES {
        return Err(bad(format!("journal of {} bytes is too large", meta.len())));
    }
    let text = std::fs::read(path).map_err(io(path))?;
    // Only complete lines count: a crash can leave a torn last line.
    let complete = match text.iter().rposition(|&b| b == b'\n') {
        Some(i) => &text[..=i],
        None => &[][..],
    };
    let mut lines = complete.split(|&b| b == b'\n').filter(|l| !l.is_empty());
    let Some(first) = lines.next() else { return Ok(None) };
    let h: Header =
        serde_json::from_slice(first).map_err(|e| bad(format!("journal header: {e}")))?;
    if h.journal != JOURNAL_NAME {
        return Err(bad(format!("not an ingest journal ({:?})", h.journal)));
    }
    let mut scenes = Vec::new();
    for (n, l) in lines.enumerate() {
        let s: JournalScene =
            serde_json::from_slice(l).map_err(|e| bad(format!("journal line {}: {e}", n + 2)))?;
        scenes.push(s);
    }
    Ok(Some((h.config_xxh3, scenes)))
}

impl Journal {
    /// (Re)write the journal with `config_xxh3` and the `done` scenes, then open it for
    /// appending.
    pub fn create(
        path: &Path,
        config_xxh3: &str,
        done: &[JournalScene],
        fsync: bool,
    ) -> Result<Self, StoreError> {
        let header = Header { journal: JOURNAL_NAME.to_owned(), config_xxh3: config_xxh3.into() };
        let mut text = serde_json::to_vec(&header).unwrap_or_default();
        text.push(b'\n');
        for s in done {
            text.extend(serde_json::to_vec(s).unwrap_or_default());
            text.push(b'\n');
        }
        write_atomic(path, &text, fsync)?;
        let file = std::fs::OpenOptions::new().append(true).open(path).map_err(io(path))?;
        Ok(Journal { path: path.to_path_buf(), file, fsync, unsynced: false })
    }

    /// Append a finished scene (written to the kernel; durable after the next
    /// [`Journal::sync`]).
    pub fn append(&mut self, s: &JournalScene) -> Result<(), StoreError> {
        let mut line = serde_json::to_vec(s).unwrap_or_default();
        line.push(b'\n');
        self.file.write_all(&line).map_err(io(&self.path))?;
        self.file.flush().map_err(io(&self.path))?;
        self.unsynced = true;
        Ok(())
    }

    /// Make every appended line durable (fsync unless disabled; nothing to do when no line
    /// was appended since the last call). Returns whether an fsync was issued.
    pub fn sync(&mut self) -> Result<bool, StoreError> {
        if !(self.fsync && self.unsynced) {
            return Ok(false);
        }
        self.file.sync_data().map_err(io(&self.path))?;
        self.unsynced = false;
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_torn_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(JOURNAL_NAME);
        assert!(read_journal(&p).unwrap().is_none());
        let a = JournalScene { scene: "a".into(), views: 3, skips: vec![] };
        let mut j = Journal::create(&p, "abc", std::slice::from_ref(&a), false).unwrap();
        let b = JournalScene { scene: "b".into(), views: 0, skips: vec![] };
        j.append(&b).unwrap();
        assert!(!j.sync().unwrap(), "fsync disabled: nothing to do");
        drop(j);
        let (h, s) = read_journal(&p).unwrap().unwrap();
        assert_eq!((h.as_str(), s.clone()), ("abc", vec![a.clone(), b]));
        let mut bytes = std::fs::read(&p).unwrap();
        bytes.extend_from_slice(b"{\"scene\":\"c\",\"vie");
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(read_journal(&p).unwrap().unwrap().1.len(), 2, "torn line ignored");
        std::fs::write(&p, b"{\"journal\":\"other\",\"config_xxh3\":\"x\"}\n").unwrap();
        assert!(read_journal(&p).is_err());
    }

    #[test]
    fn sync_fsyncs_only_after_appends() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(JOURNAL_NAME);
        let mut j = Journal::create(&p, "abc", &[], true).unwrap();
        assert!(!j.sync().unwrap(), "nothing appended since create (which is durable)");
        let a = JournalScene { scene: "a".into(), views: 1, skips: vec![] };
        j.append(&a).unwrap();
        // Appended lines are in the file before any sync (a killed process loses none).
        assert_eq!(read_journal(&p).unwrap().unwrap().1, vec![a.clone()]);
        assert!(j.sync().unwrap());
        assert!(!j.sync().unwrap(), "already durable");
        j.append(&a).unwrap();
        j.append(&a).unwrap();
        assert!(j.sync().unwrap());
        assert_eq!(read_journal(&p).unwrap().unwrap().1.len(), 3);
    }
}
