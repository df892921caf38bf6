#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Crash safety of `ingest`: a child process (this test binary, running the ignored
//! `child_ingest` test) is killed with SIGKILL mid-run; rerunning the same ingest keeps the
//! completed shards and finished scenes, reads only the rest, and produces a store
//! byte-identical to an uninterrupted run.

mod store_support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use geloc_ingest::run::ingest;
use geloc_ingest::store::{StoreOptions, ViewStoreReader};
use geloc_shard::MANIFEST_NAME;
use store_support::{dir_bytes, opts, Fake, FakeScene};

const ENV_ROOT: &str = "GELOC_STORE_CHILD_ROOT";
const ENV_OUT: &str = "GELOC_STORE_CHILD_OUT";
const ENV_DELAY: &str = "GELOC_STORE_CHILD_DELAY_MS";

fn fake() -> Fake {
    let mut scenes: Vec<FakeScene> =
        (0..14).map(|i| FakeScene::new(&format!("scene{i:02}"), 5 + i % 3)).collect();
    scenes[4].skip_frames = vec![1];
    scenes[9].bad = true;
    Fake::new(scenes)
}

fn run(root: &Path, out: &Path, delay_ms: u64, threads: usize) -> geloc_ingest::run::IngestReport {
    let mut f = fake();
    f.delay_ms = delay_ms;
    let mut o = opts(root, out, threads);
    // ~2-3 KB records, 6 KB shards: shards roll over inside scenes.
    o.store = Some(StoreOptions { target_shard_bytes: 6000, ..StoreOptions::default() });
    o.fsync = true;
    ingest(&f, &o).unwrap()
}

/// The child: ingests slowly so that the parent can kill it mid-run.
#[test]
#[ignore = "run by sigkill_mid_run_then_rerun_is_byte_identical as a child process"]
fn child_ingest() {
    let (Ok(root), Ok(out)) = (std::env::var(ENV_ROOT), std::env::var(ENV_OUT)) else { return };
    let delay = std::env::var(ENV_DELAY).ok().and_then(|d| d.parse().ok()).unwrap_or(0);
    run(Path::new(&root), Path::new(&out), delay, 1);
}

fn shard_count(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter(|e| {
                e.as_ref().is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".gshd"))
            })
            .count()
        })
        .unwrap_or(0)
}

#[test]
fn sigkill_mid_run_then_rerun_is_byte_identical() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("raw");
    std::fs::create_dir_all(&root).unwrap();
    let reference = d.path().join("reference");
    let rep = run(&root, &reference, 0, 2);
    let want = dir_bytes(&reference);
    let total_shards = shard_count(&reference);
    assert!(total_shards >= 6, "{total_shards} shards");

    let crashed: PathBuf = d.path().join("crashed");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_ingest", "--ignored", "--nocapture", "--test-threads", "1"])
        .env(ENV_ROOT, &root)
        .env(ENV_OUT, &crashed)
        .env(ENV_DELAY, "40")
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while shard_count(&crashed) < 3 {
        assert!(Instant::now() < deadline, "child made no progress");
        assert!(child.try_wait().unwrap().is_none(), "child finished before it was killed");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!crashed.join(MANIFEST_NAME).exists(), "killed before the commit point");
    assert!(ViewStoreReader::open(&crashed).is_err());
    let before = shard_count(&crashed);
    assert!(before < total_shards, "killed mid-run: {before} of {total_shards} shards");

    let resumed = run(&root, &crashed, 0, 2);
    println!(
        "killed after {before} of {total_shards} shards; resumed {} records and {} scenes of {}",
        resumed.resumed_records,
        resumed.resumed_scenes,
        rep.meta.scenes.len() + 1
    );
    assert!(resumed.resumed_records > 0, "the rerun kept nothing");
    assert_eq!(dir_bytes(&crashed), want, "resumed store differs from an uninterrupted run");
    assert_eq!(resumed.log, rep.log);

    // A rerun of a complete store changes nothing and reads nothing.
    let again = run(&root, &crashed, 0, 1);
    assert_eq!(again.resumed_records, rep.meta.views);
    assert_eq!(dir_bytes(&crashed), want);
}

#[test]
fn resume_after_truncated_shard_and_torn_journal() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("raw");
    std::fs::create_dir_all(&root).unwrap();
    let reference = d.path().join("reference");
    run(&root, &reference, 0, 1);
    let want = dir_bytes(&reference);
    // Simulate a crash: copy the completed store, drop the manifest and store.json, cut a
    // middle shard in half (it must be rewritten, with every shard after it), and tear the
    // journal's last line.
    let out = d.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    for (name, bytes) in &want {
        std::fs::write(out.join(name), bytes).unwrap();
    }
    std::fs::remove_file(out.join(MANIFEST_NAME)).unwrap();
    std::fs::remove_file(out.join("store.json")).unwrap();
    let cut = out.join(geloc_shard::shard_file_name("views", 3));
    let len = std::fs::metadata(&cut).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&cut).unwrap();
    f.set_len(len / 2).unwrap();
    let j = out.join("ingest_journal.jsonl");
    let mut jb = std::fs::read(&j).unwrap();
    jb.truncate(jb.len() - 10);
    std::fs::write(&j, &jb).unwrap();
    let rep = run(&root, &out, 0, 2);
    assert!(rep.resumed_records > 0 && rep.resumed_scenes > 0);
    assert_eq!(dir_bytes(&out), want);
}
