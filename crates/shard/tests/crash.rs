//! Crash safety: a writer process killed with SIGKILL mid-shard leaves no file that a reader
//! accepts as complete beyond the shards it had finished, no manifest, and a rerun produces
//! the same bytes as an uninterrupted run.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use geloc_shard::{ReadOptions, ShardReader, ShardSet, MANIFEST_NAME};

const BIN: &str = env!("CARGO_BIN_EXE_geloc-shard-sample");
// ~1 MB records, ~10 MB shards: larger than the writer's 4 MiB direct-I/O staging buffer (and
// its 256 KiB buffer where it writes through the page cache), so a shard in progress is
// visible on disk as a growing `.tmp`.
const ARGS: [&str; 6] = ["--records", "40", "--rgb-bytes", "1000000", "--target-bytes", "10000000"];

fn dir_bytes(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect()
}

fn names(dir: &Path) -> Vec<String> {
    dir_bytes(dir).into_keys().collect()
}

#[test]
fn sigkill_mid_shard_then_rerun_matches_uninterrupted_run() {
    let reference = tempfile::tempdir().unwrap();
    let st = Command::new(BIN).arg(reference.path()).args(ARGS).status().unwrap();
    assert!(st.success());
    let want = dir_bytes(reference.path());
    assert!(want.len() >= 4, "several shards plus the manifest: {:?}", want.keys());

    let crashed = tempfile::tempdir().unwrap();
    let mut child = Command::new(BIN)
        .arg(crashed.path())
        .args(ARGS)
        .args(["--delay-ms", "15"])
        .spawn()
        .unwrap();
    // Wait until one shard is complete and the next one is partly on disk (shorter than the
    // same shard of the uninterrupted run).
    let deadline = Instant::now() + Duration::from_secs(60);
    let partial_now = |dir: &Path| {
        names(dir).iter().filter_map(|f| f.strip_suffix(".tmp").map(str::to_owned)).any(|fin| {
            let len =
                std::fs::metadata(dir.join(format!("{fin}.tmp"))).map(|m| m.len()).unwrap_or(0);
            len > 0 && (len as usize) < want.get(&fin).map_or(0, Vec::len)
        })
    };
    loop {
        let done = names(crashed.path()).iter().any(|f| f.ends_with(".gshd"));
        if done && partial_now(crashed.path()) {
            break;
        }
        assert!(Instant::now() < deadline, "writer never reached the middle of a shard");
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();

    let after = names(crashed.path());
    assert!(!after.contains(&MANIFEST_NAME.to_string()), "no commit point after a crash");
    assert!(ShardSet::open(crashed.path().join(MANIFEST_NAME), ReadOptions::default()).is_err());
    let mut partials = 0;
    for f in &after {
        let p = crashed.path().join(f);
        let opened = ShardReader::open(&p);
        if f.ends_with(".tmp") {
            partials += 1;
            let fin = f.strip_suffix(".tmp").unwrap();
            assert!(std::fs::read(&p).unwrap().len() < want[fin].len(), "{f} is mid-shard");
            assert!(
                matches!(opened, Err(geloc_shard::ShardError::Truncated { .. })),
                "{f}: a partial shard must never open: {opened:?}"
            );
        } else {
            // Completed shards are whole and identical to the uninterrupted run.
            assert!(opened.unwrap().verify_all().bad.is_empty());
            assert_eq!(std::fs::read(&p).unwrap(), want[f]);
        }
    }
    assert_eq!(partials, 1);

    let st = Command::new(BIN).arg(crashed.path()).args(ARGS).status().unwrap();
    assert!(st.success());
    assert_eq!(dir_bytes(crashed.path()), want, "rerun must match the uninterrupted run");
}
