#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Crash-safety matrix of the `geloc` binary: every stage that writes files (synth, ingest,
//! pairs mine, build, check) is started as a child process and killed with SIGKILL
//! (`Child::kill`) at a series of deterministic progress points: the k-th file, shard, journal
//! line or progress line observed on disk or on stderr, or the moment a temporary output
//! appears. After each kill every output is opened with its reader: a file either opens and
//! is byte-identical to the same file of an uninterrupted run (a consistent earlier state),
//! or it is refused with an error (temporary `.tmp` files, a store or shard set without its
//! manifest). Then the same command is rerun in the same directory and the whole output
//! must be byte-identical to the uninterrupted run.
//!
//! Where the kill landed varies with the machine's load (the child is killed as soon as the
//! parent observes the progress point); every point is printed, and each must have killed a
//! running child (exit by signal, never a completed run).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use geloc_shard::{ReadOptions, ShardReader, ShardSet, MANIFEST_NAME};

const BIN: &str = env!("CARGO_BIN_EXE_geloc");
const LAYOUT: &str = "co3d";

/// Every file under `dir` (relative path -> bytes), recursively, sorted.
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else if let Ok(b) = std::fs::read(&p) {
                let rel = p.strip_prefix(base).unwrap().to_string_lossy().into_owned();
                out.insert(rel, b);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn file_count(dir: &Path, suffix: &str) -> usize {
    tree_names(dir).iter().filter(|n| n.ends_with(suffix)).count()
}

fn tree_names(dir: &Path) -> Vec<String> {
    fn walk(base: &Path, d: &Path, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().to_string_lossy().into_owned());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out
}

fn geloc(args: &[&str]) -> std::process::Output {
    let out = Command::new(BIN).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "geloc {args:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// What the parent watches before it kills the child.
#[derive(Debug, Clone, Copy)]
enum Trigger {
    /// At least `n` files ending with the suffix exist under the output directory.
    Files(&'static str, usize),
    /// The output's ingest journal has at least `n` lines.
    JournalLines(usize),
    /// At least `n` stderr lines starting with the prefix were printed.
    Stderr(&'static str, usize),
    /// `n` milliseconds after the start (for `check`, which writes nothing before its end and
    /// prints no progress).
    AfterMs(u64),
    /// A file ending with the suffix, written by this run (modified after it started), has
    /// at least `n` bytes (the run writes through the page cache: see [`kill_at`]).
    TmpBytes(&'static str, u64),
}

impl Trigger {
    fn reached(self, out: &Path, lines: &AtomicUsize, start: SystemTime) -> bool {
        match self {
            Trigger::Files(suffix, n) => file_count(out, suffix) >= n,
            Trigger::JournalLines(n) => std::fs::read(out.join("ingest_journal.jsonl"))
                .is_ok_and(|b| b.iter().filter(|&&c| c == b'\n').count() >= n),
            Trigger::Stderr(_, n) => lines.load(Ordering::SeqCst) >= n,
            Trigger::AfterMs(ms) => start.elapsed().is_ok_and(|e| e >= Duration::from_millis(ms)),
            Trigger::TmpBytes(suffix, n) => tree_names(out).iter().any(|f| {
                f.ends_with(suffix)
                    && std::fs::metadata(out.join(f))
                        .is_ok_and(|m| m.len() >= n && m.modified().is_ok_and(|t| t >= start))
            }),
        }
    }
}

/// Start `geloc args`, kill it with SIGKILL when `trigger` is reached; panics if the child
/// exits first, except at a timed point (`AfterMs`), where a completed run is accepted.
/// Returns the names of the files present right after the kill (or the completion) and
/// whether the child was killed.
fn kill_at(args: &[&str], out: &Path, trigger: Trigger) -> (Vec<String>, bool) {
    let start = SystemTime::now();
    let mut cmd = Command::new(BIN);
    if matches!(trigger, Trigger::TmpBytes(..)) {
        // With direct I/O a durable shard's bytes reach its file in 4 MiB steps or at its
        // end, just before the rename, so a small shard is never seen half-written: these
        // points kill a run of the page-cache path (`GELOC_DIRECT_IO=off`, what file systems
        // without `O_DIRECT` get), whose file grows as it is written. The other points kill
        // direct-I/O runs, and every resume runs in the default mode.
        cmd.env("GELOC_DIRECT_IO", "off");
    }
    let mut child = cmd.args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let lines = Arc::new(AtomicUsize::new(0));
    let stderr = child.stderr.take().unwrap();
    let prefix = match trigger {
        Trigger::Stderr(p, _) => p,
        _ => "\u{0}",
    };
    let counter = Arc::clone(&lines);
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.starts_with(prefix) {
                counter.fetch_add(1, Ordering::SeqCst);
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(600);
    while !trigger.reached(out, &lines, start) {
        if let Some(st) = child.try_wait().unwrap() {
            if matches!(trigger, Trigger::AfterMs(_)) {
                // A timed point on a fast machine: the stage completed before the kill. Its
                // outputs are still checked like any leftovers (they must equal the reference).
                reader.join().unwrap();
                println!("geloc {args:?} completed ({st}) before {trigger:?}: not killed");
                let mut names = tree_names(out);
                names.sort();
                return (names, false);
            }
            panic!("geloc {args:?} finished ({st}) before {trigger:?} was observed");
        }
        assert!(Instant::now() < deadline, "no progress towards {trigger:?}");
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap(); // SIGKILL
    let st = child.wait().unwrap();
    reader.join().unwrap();
    assert_eq!(st.signal(), Some(9), "geloc {args:?} at {trigger:?}: {st} (completed?)");
    let mut names = tree_names(out);
    names.sort();
    (names, true)
}

/// After a kill: every file is either refused by its reader (temporaries, an uncommitted
/// set) or opens and equals the uninterrupted run's file. Returns a short description.
fn check_after_kill(out: &Path, want: &BTreeMap<String, Vec<u8>>, names: &[String]) -> String {
    let (mut tmps, mut kept, mut complete_tmps) = (0usize, 0usize, 0usize);
    let committed = names.iter().any(|n| n == MANIFEST_NAME);
    for n in names {
        let p = out.join(n);
        let bytes = std::fs::read(&p).unwrap();
        if n.ends_with(".tmp") {
            if refuse_tmp(&p, n, want) {
                complete_tmps += 1;
            } else {
                tmps += 1;
            }
            continue;
        }
        if n.ends_with(".gshd") {
            let r = ShardReader::open(&p)
                .unwrap_or_else(|e| panic!("{n}: a completed shard must open: {e}"));
            assert!(r.verify_all().bad.is_empty(), "{n}: bad records");
        }
        if n == "ingest_journal.jsonl" {
            // Append-only resume state; a torn last line is allowed (the resume test of
            // geloc-ingest covers it). It must be a prefix of the final journal.
            let full = &want[n];
            assert!(full.starts_with(&bytes), "{n} is not a prefix of the final journal");
            continue;
        }
        kept += 1;
        assert!(want.get(n) == Some(&bytes), "{n}: differs from the uninterrupted run");
    }
    if names.iter().any(|n| n.ends_with(".gshd")) && !committed {
        assert!(
            ShardSet::open(out.join(MANIFEST_NAME), ReadOptions::default()).is_err(),
            "an uncommitted shard set must not open"
        );
    }
    format!(
        "{kept} final files kept, {tmps} partial temporaries refused, {complete_tmps} complete \
         temporaries identical to the final file, committed: {committed}"
    )
}

/// A temporary file must be refused by the reader of its final format, unless it is already
/// complete (killed between the last write and the rename): then it must be byte-identical
/// to the final file of the uninterrupted run.
fn refuse_tmp(p: &Path, name: &str, want: &BTreeMap<String, Vec<u8>>) -> bool {
    let fin = name.strip_suffix(".tmp").unwrap();
    let whole = || std::fs::read(p).ok().as_ref() == want.get(fin);
    if name.ends_with(".gshd.tmp") {
        match ShardReader::open(p) {
            Err(_) => false,
            Ok(r) => {
                assert!(r.verify_all().bad.is_empty(), "{name}: opened with bad records");
                assert!(whole(), "{name}: opened but differs from the final {fin}");
                true
            }
        }
    } else if name.ends_with(".parquet.tmp") {
        let len = std::fs::metadata(p).unwrap().len();
        let parsed =
            geloc_pairs::table::read_table(p).is_ok() || geloc_qa::table::read_checks(p).is_ok();
        if parsed {
            assert!(whole(), "{name} ({len} bytes): a partial parquet table parsed");
        }
        parsed
    } else {
        false
    }
}

/// The raw data, view store, pair table and shard set of an uninterrupted run.
struct Reference {
    dir: tempfile::TempDir,
}

impl Reference {
    fn raw(&self) -> PathBuf {
        self.dir.path().join("raw")
    }
    fn store(&self) -> PathBuf {
        self.dir.path().join("store")
    }
    fn pairs(&self) -> PathBuf {
        self.dir.path().join("pairs")
    }
    fn shards(&self) -> PathBuf {
        self.dir.path().join("shards")
    }
    fn qa(&self) -> PathBuf {
        self.dir.path().join("qa")
    }
}

fn synth_args(out: &Path) -> Vec<String> {
    let o = s(out).to_string();
    let a = ["--width", "512", "--height", "384", "--scenes", "8", "--frames", "10"];
    ["synth", "--layout", LAYOUT, a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], "--out", &o]
        .map(String::from)
        .to_vec()
}

fn ingest_args(root: &Path, out: &Path) -> Vec<String> {
    let (r, o) = (s(root).to_string(), s(out).to_string());
    [
        "ingest",
        "--dataset",
        LAYOUT,
        "--root",
        &r,
        "--out",
        &o,
        "--threads",
        "1",
        "--shard-mb",
        "1",
        "--quiet",
    ]
    .map(String::from)
    .to_vec()
}

fn pairs_args(store: &Path, out: &Path) -> Vec<String> {
    ["pairs", "mine", "--store", s(store), "--out", s(out)].map(String::from).to_vec()
}

fn build_args(store: &Path, pairs: &Path, out: &Path) -> Vec<String> {
    let table = pairs.join(format!("{LAYOUT}.parquet"));
    ["build", "--store", s(store), "--pairs", s(&table), "--out", s(out), "--shard-bytes", "400000"]
        .map(String::from)
        .to_vec()
}

fn check_args(shards: &Path, out: &Path) -> Vec<String> {
    let m = shards.join(MANIFEST_NAME);
    ["check", "--shards", s(&m), "--out", s(out)].map(String::from).to_vec()
}

fn refs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn reference() -> Reference {
    let r = Reference { dir: tempfile::tempdir().unwrap() };
    geloc(&refs(&synth_args(&r.raw())));
    geloc(&refs(&ingest_args(&r.raw(), &r.store())));
    geloc(&refs(&pairs_args(&r.store(), &r.pairs())));
    geloc(&refs(&build_args(&r.store(), &r.pairs(), &r.shards())));
    // `check` exits 1 when a QA gate fails; both are complete runs with outputs.
    let st = Command::new(BIN).args(refs(&check_args(&r.shards(), &r.qa()))).output().unwrap();
    assert!(st.status.code().is_some_and(|c| c <= 1), "check: {st:?}");
    r
}

/// Kill `args` (writing `out`) at every trigger, check the leftovers, rerun, compare.
fn matrix(
    stage: &str,
    args: &[String],
    out: &Path,
    want: &BTreeMap<String, Vec<u8>>,
    at: &[Trigger],
) {
    let args = refs(args);
    let mut kills = 0;
    for (i, &t) in at.iter().enumerate() {
        // Each point starts from the state the previous point left behind (kills pile up),
        // except the first, which starts from an empty directory.
        let (names, killed) = kill_at(&args, out, t);
        kills += usize::from(killed);
        let what = check_after_kill(out, want, &names);
        println!("{stage} kill {i} at {t:?}: {} files; {what}", names.len());
    }
    let st = Command::new(BIN).args(&args).output().unwrap();
    assert!(st.status.code().is_some_and(|c| c <= 1), "{stage} rerun: {st:?}");
    let got = tree(out);
    let diff: Vec<&String> =
        want.keys().chain(got.keys()).filter(|k| want.get(*k) != got.get(*k)).collect();
    assert!(
        diff.is_empty(),
        "{stage}: resumed output differs from the uninterrupted run: {diff:?}"
    );
    println!(
        "{stage}: resumed after {kills} kills ({} points, {} completed before their timed \
         kill), {} files byte-identical",
        at.len(),
        at.len() - kills,
        got.len()
    );
}

#[test]
fn sigkill_every_stage_then_resume_is_byte_identical() {
    let r = reference();
    let work = tempfile::tempdir().unwrap();
    let mut points = 0;

    let raw = work.path().join("raw");
    let want = tree(&r.raw());
    let n = want.len();
    let at = [Trigger::Files("", n / 5), Trigger::Files("", n / 2), Trigger::Files("", 4 * n / 5)];
    matrix("synth", &synth_args(&raw), &raw, &want, &at);
    points += at.len();

    let store = work.path().join("store");
    let want = tree(&r.store());
    let shards = want.keys().filter(|k| k.ends_with(".gshd")).count();
    assert!(shards >= 4, "the reference store has {shards} shards");
    let at = [
        Trigger::JournalLines(2),
        Trigger::TmpBytes(".gshd.tmp", 1),
        Trigger::Files(".gshd", 1),
        Trigger::TmpBytes(".gshd.tmp", 300_000),
        Trigger::Files(".gshd", 2),
        Trigger::JournalLines(5),
        Trigger::Files(".gshd", shards - 1),
    ];
    matrix("ingest", &ingest_args(&r.raw(), &store), &store, &want, &at);
    points += at.len();

    let pairs = work.path().join("pairs");
    let want = tree(&r.pairs());
    let at = [
        Trigger::Stderr("scene ", 1),
        Trigger::Stderr("scene ", 3),
        Trigger::Stderr("scene ", 5),
        Trigger::Stderr("scene ", 7),
    ];
    matrix("pairs mine", &pairs_args(&r.store(), &pairs), &pairs, &want, &at);
    points += at.len();

    let shards_out = work.path().join("shards");
    let want = tree(&r.shards());
    let n = want.keys().filter(|k| k.ends_with(".gshd")).count();
    assert!(n >= 4, "the reference shard set has {n} shards");
    let at = [
        Trigger::TmpBytes(".gshd.tmp", 1),
        Trigger::Files(".gshd", 1),
        Trigger::TmpBytes(".gshd.tmp", 150_000),
        Trigger::Files(".gshd", n / 2),
        Trigger::Files(".gshd", 3 * n / 4),
        Trigger::Files(".gshd", n - 1),
    ];
    matrix("build", &build_args(&r.store(), &r.pairs(), &shards_out), &shards_out, &want, &at);
    points += at.len();

    let qa = work.path().join("qa");
    let want = tree(&r.qa());
    let at = [Trigger::AfterMs(200), Trigger::AfterMs(800)];
    matrix("check", &check_args(&r.shards(), &qa), &qa, &want, &at);
    points += at.len();

    println!("{points} kill points across 5 stages");
    assert!(points >= 20);
}
