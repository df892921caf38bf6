//! `--partition i/N` for every stage (docs/SCALE.md): the clap parser of
//! [`geloc_core::Partition`] (a scene belongs to partition `xxh3("<dataset>/<scene>") % N`)
//! and the `partition.json` marker a partitioned stage writes into its output directory so
//! that `geloc merge` can check it has every partition exactly once.
//!
//! The marker is written only for N > 1: `--partition 0/1` (the default) is a single run and
//! writes exactly what a run without the flag writes. View stores record their partition in
//! `store.json` (`config.partition`) instead.

use std::path::Path;

use anyhow::{bail, Context};
use geloc_core::Partition;
use serde_json::json;

/// File name of the partition marker inside a partitioned stage's output directory.
pub const MARKER: &str = "partition.json";
/// The marker's `format` value.
pub const MARKER_FORMAT: &str = "geloc-partition";

/// Help text of the `--partition` option.
pub const HELP: &str = "Process only partition i of N (0 <= i < N): the scenes with \
    xxh3(\"<dataset>/<scene>\") % N == i; merge the N outputs with `geloc merge` \
    (docs/SCALE.md)";

/// clap value parser of `i/N`.
pub fn parse(s: &str) -> Result<Partition, String> {
    s.parse::<Partition>().map_err(|e| e.to_string())
}

/// Write `DIR/partition.json` for `stage` (nothing for 0/1).
pub fn write_marker(dir: &Path, stage: &str, part: Partition) -> anyhow::Result<()> {
    write_marker_with(dir, stage, part, None)
}

/// [`write_marker`] with an extra `data` member (what the stage's merge needs besides the
/// output files, e.g. the checker's notes).
pub fn write_marker_with(
    dir: &Path,
    stage: &str,
    part: Partition,
    data: Option<serde_json::Value>,
) -> anyhow::Result<()> {
    if part.is_all() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut v = json!({
        "format": MARKER_FORMAT, "stage": stage, "index": part.index(), "count": part.count(),
    });
    if let (Some(d), Some(o)) = (data, v.as_object_mut()) {
        o.insert("data".into(), d);
    }
    let mut text = serde_json::to_vec_pretty(&v)?;
    text.push(b'\n');
    let path = dir.join(MARKER);
    let tmp = dir.join(format!("{MARKER}.tmp"));
    std::fs::write(&tmp, &text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The partition recorded in `DIR/partition.json` for `stage` (0/1 when there is none).
pub fn read_marker(dir: &Path, stage: &str) -> anyhow::Result<Partition> {
    Ok(read_marker_with(dir, stage)?.0)
}

/// The partition and the `data` member (`Null` when absent) of `DIR/partition.json`.
pub fn read_marker_with(dir: &Path, stage: &str) -> anyhow::Result<(Partition, serde_json::Value)> {
    let path = dir.join(MARKER);
    let text = match std::fs::read(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok((Partition::ALL, serde_json::Value::Null))
        }
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    anyhow::ensure!(text.len() < 1 << 16, "{}: too large for a partition marker", path.display());
    let v: serde_json::Value =
        serde_json::from_slice(&text).with_context(|| format!("{}: JSON", path.display()))?;
    let field = |k: &str| v.get(k).cloned().unwrap_or(serde_json::Value::Null);
    if field("format") != MARKER_FORMAT {
        bail!("{}: not a geloc partition marker", path.display());
    }
    if field("stage") != stage {
        bail!("{}: written by stage {}, not {stage}", path.display(), field("stage"));
    }
    let (Some(i), Some(n)) = (field("index").as_u64(), field("count").as_u64()) else {
        bail!("{}: index and count must be integers", path.display());
    };
    let p = Partition::new(i, n).with_context(|| format!("{}", path.display()))?;
    Ok((p, field("data")))
}

/// Check that `parts` are exactly the partitions 0..N of one N (any order); `dirs` names
/// them in errors.
pub fn check_complete(parts: &[Partition], dirs: &[&Path]) -> anyhow::Result<()> {
    let Some(first) = parts.first() else { bail!("no partition outputs given") };
    let n = first.count();
    let mut seen: Vec<Option<&Path>> = vec![None; usize::try_from(n)?.min(1 << 20)];
    for (p, d) in parts.iter().zip(dirs) {
        if p.count() != n {
            bail!(
                "{}: partition {p}, but {} is a partition of {n}",
                d.display(),
                dirs[0].display()
            );
        }
        let slot = seen.get_mut(usize::try_from(p.index())?).context("partition index")?;
        if let Some(other) = slot {
            bail!("partition {p} given twice: {} and {}", other.display(), d.display());
        }
        *slot = Some(d);
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        bail!("partitions missing: {} (give all N partition outputs)", missing.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_markers_and_completeness() {
        assert_eq!(parse("1/3").unwrap(), Partition::new(1, 3).unwrap());
        assert!(parse("3/3").unwrap_err().contains("i/N"));
        let t = tempfile::tempdir().unwrap();
        let d = t.path();
        write_marker(d, "pairs", Partition::ALL).unwrap();
        assert!(!d.join(MARKER).exists(), "0/1 writes no marker");
        assert_eq!(read_marker(d, "pairs").unwrap(), Partition::ALL);
        write_marker(d, "pairs", Partition::new(2, 7).unwrap()).unwrap();
        assert_eq!(read_marker(d, "pairs").unwrap(), Partition::new(2, 7).unwrap());
        assert!(read_marker(d, "build").unwrap_err().to_string().contains("stage"));
        let p = |i, n| Partition::new(i, n).unwrap();
        let (a, b, c) = (Path::new("a"), Path::new("b"), Path::new("c"));
        check_complete(&[p(1, 2), p(0, 2)], &[a, b]).unwrap();
        assert!(check_complete(&[p(0, 3), p(2, 3)], &[a, b])
            .unwrap_err()
            .to_string()
            .contains("1/3"));
        assert!(check_complete(&[p(0, 2), p(0, 2)], &[a, b])
            .unwrap_err()
            .to_string()
            .contains("twice"));
        assert!(check_complete(&[p(0, 2), p(1, 3), p(1, 2)], &[a, b, c]).is_err());
    }
}
