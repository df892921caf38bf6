//! Shared by `partition_merge` and `determinism_threads`: a small synthetic raw set of
//! several datasets in their native layouts (written once per test binary), the pipeline
//! (ingest -> pairs mine -> build -> check) run through the `geloc` binary, the merges, and
//! a recursive listing of every output file with its bytes.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// (dataset, scenes) of the synthetic raw set: 3 datasets, 10 scenes.
pub const DATASETS: &[(&str, usize)] = &[("blendedmvs", 4), ("staticthings3d", 3), ("habitat", 3)];
/// Frames per scene.
pub const FRAMES: usize = 4;
/// View-store shard size (MiB) and training-shard size (bytes): small, so that the stores
/// and training sets roll over to several shards and the merges must reproduce rollover.
pub const STORE_SHARD_MB: &str = "1";
pub const TRAIN_SHARD_BYTES: &str = "600000";

pub fn geloc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_geloc"))
}

/// Run and return the exit code; panics with the output on codes other than `ok`.
pub fn run(cmd: &mut Command, ok: &[i32]) -> i32 {
    let out = cmd.output().unwrap();
    let code = out.status.code().unwrap_or(-1);
    assert!(
        ok.contains(&code),
        "{cmd:?} exited {code}\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    code
}

/// Write the raw set under `dir/raw/<dataset>`.
pub fn write_raw(dir: &Path) -> PathBuf {
    let raw = dir.join("raw");
    for (ds, scenes) in DATASETS {
        run(
            geloc()
                .args(["synth", "--layout", ds, "--scenes", &scenes.to_string()])
                .args([
                    "--frames",
                    &FRAMES.to_string(),
                    "--width",
                    "512",
                    "--height",
                    "384",
                    "--seed",
                    "3",
                    "--out",
                ])
                .arg(raw.join(ds)),
            &[0],
        );
    }
    raw
}

/// Options of one pipeline run.
#[derive(Debug, Clone)]
pub struct RunOpts {
    /// `--partition` value.
    pub partition: String,
    /// `RAYON_NUM_THREADS` and `geloc ingest --threads`; `None` leaves both unset.
    pub threads: Option<usize>,
}

/// Run the pipeline for one partition into `out` (stores/, pairs/, train/, qa/); returns the
/// exit code of `geloc check` (0, or 1 when a QA gate is exceeded).
pub fn pipeline(raw: &Path, out: &Path, o: &RunOpts) -> i32 {
    let env = |c: &mut Command| {
        if let Some(t) = o.threads {
            c.env("RAYON_NUM_THREADS", t.to_string());
        } else {
            c.env_remove("RAYON_NUM_THREADS");
        }
    };
    let mut stores = Vec::new();
    for (ds, _) in DATASETS {
        let store = out.join("stores").join(ds);
        let mut c = geloc();
        c.args(["ingest", "--dataset", ds, "--quiet", "--partition", &o.partition])
            .args(["--shard-mb", STORE_SHARD_MB, "--root"])
            .arg(raw.join(ds))
            .arg("--out")
            .arg(&store);
        if let Some(t) = o.threads {
            c.args(["--threads", &t.to_string()]);
        }
        env(&mut c);
        run(&mut c, &[0]);
        let mut c = geloc();
        c.args(["pairs", "mine", "--partition", &o.partition, "--store"])
            .arg(&store)
            .arg("--out")
            .arg(out.join("pairs"));
        env(&mut c);
        run(&mut c, &[0]);
        stores.push(store);
    }
    let mut c = geloc();
    c.args(["build", "--partition", &o.partition, "--shard-bytes", TRAIN_SHARD_BYTES]);
    for s in &stores {
        c.arg("--store").arg(s);
    }
    let mut tables: Vec<PathBuf> = std::fs::read_dir(out.join("pairs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
        .collect();
    tables.sort();
    for t in &tables {
        c.arg("--pairs").arg(t);
    }
    c.arg("--out").arg(out.join("train"));
    env(&mut c);
    run(&mut c, &[0]);
    let mut c = geloc();
    c.args(["check", "--partition", &o.partition, "--shards"])
        .arg(out.join("train").join("manifest.json"))
        .arg("--out")
        .arg(out.join("qa"));
    env(&mut c);
    run(&mut c, &[0, 1])
}

/// Merge the partition outputs `parts` into `out` (same layout as [`pipeline`]); returns
/// the exit code of `geloc merge check`.
pub fn merge(parts: &[PathBuf], out: &Path) -> i32 {
    for (ds, _) in DATASETS {
        let mut c = geloc();
        c.args(["merge", "ingest", "--out"]).arg(out.join("stores").join(ds));
        for p in parts {
            c.arg(p.join("stores").join(ds));
        }
        run(&mut c, &[0]);
    }
    let mut c = geloc();
    c.args(["merge", "pairs", "--out"]).arg(out.join("pairs"));
    c.args(parts.iter().map(|p| p.join("pairs")));
    run(&mut c, &[0]);
    let mut c = geloc();
    c.args(["merge", "build", "--shard-bytes", TRAIN_SHARD_BYTES, "--out"]).arg(out.join("train"));
    c.args(parts.iter().map(|p| p.join("train")));
    run(&mut c, &[0]);
    let mut c = geloc();
    c.args(["merge", "check", "--out"]).arg(out.join("qa"));
    c.args(parts.iter().map(|p| p.join("qa")));
    run(&mut c, &[0, 1])
}

/// Every file under `dir` (relative path with `/`) and its bytes, sorted.
pub fn listing(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap();
                let rel: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                out.insert(rel.join("/"), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(dir, dir, &mut m);
    m
}

/// Assert that two listings are equal, naming the first differing file.
pub fn assert_same(got: &BTreeMap<String, Vec<u8>>, want: &BTreeMap<String, Vec<u8>>, what: &str) {
    let gk: Vec<&String> = got.keys().collect();
    let wk: Vec<&String> = want.keys().collect();
    assert_eq!(gk, wk, "{what}: file lists differ");
    for (k, v) in want {
        assert!(got[k] == *v, "{what}: {k} differs ({} vs {} bytes)", got[k].len(), v.len());
    }
}
