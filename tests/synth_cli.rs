//! `geloc synth` end to end: byte-identical output for the same seed, different output for a
//! different seed, the documented layout, exit code 2 on bad input, help with an example.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn geloc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_geloc")).args(args).output().unwrap()
}

fn synth(rig: &str, frames: &str, seed: &str, out: &Path) -> Output {
    let out = out.to_str().unwrap();
    let args = [
        "synth", "--rig", rig, "--frames", frames, "--width", "64", "--height", "48", "--seed",
        seed, "--out", out,
    ];
    geloc(&args)
}

/// Every file under `dir`, by relative path, with its bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for entry in fs::read_dir(dir).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(p.strip_prefix(root).unwrap().to_path_buf(), fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

#[test]
fn same_seed_gives_byte_identical_files() {
    let tmp = tempfile::tempdir().unwrap();
    for (rig, frames) in [("drive", "10"), ("stereo", "4"), ("indoor", "3")] {
        let (a, b, c) = (
            tmp.path().join(format!("{rig}-a")),
            tmp.path().join(format!("{rig}-b")),
            tmp.path().join(format!("{rig}-c")),
        );
        for (dir, seed) in [(&a, "5"), (&b, "5"), (&c, "6")] {
            let out = synth(rig, frames, seed, dir);
            assert!(out.status.success(), "{rig}: {}", String::from_utf8_lossy(&out.stderr));
        }
        let (ta, tb, tc) = (tree(&a), tree(&b), tree(&c));
        let n: usize = frames.parse().unwrap();
        assert_eq!(ta.len(), 1 + 4 * n, "{rig}: files {:?}", ta.keys().collect::<Vec<_>>());
        assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
        for (path, bytes) in &ta {
            assert!(
                bytes == &tb[path],
                "{rig}: {} differs between two runs with seed 5",
                path.display()
            );
        }
        let rgb = PathBuf::from("rgb/000000.png");
        assert_ne!(ta[&rgb], tc[&rgb], "{rig}: seeds 5 and 6 give the same first image");
    }
}

#[test]
fn writes_the_documented_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("walk");
    let out = synth("walk", "3", "1", &dir);
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.contains("wrote 3 frames"), "{stdout}");
    let scene: serde_json::Value =
        serde_json::from_slice(&fs::read(dir.join("scene.json")).unwrap()).unwrap();
    assert_eq!(scene["format"], "geloc-synth-neutral");
    assert_eq!(scene["rig"], "walk");
    assert_eq!(scene["dataset_has_depth"], false);
    assert_eq!(scene["frames"].as_array().unwrap().len(), 3);
    let cam: serde_json::Value =
        serde_json::from_slice(&fs::read(dir.join("cameras/000002.json")).unwrap()).unwrap();
    assert_eq!(cam["K"][2], serde_json::json!([0.0, 0.0, 1.0]));
    assert_eq!(cam["world_from_cam"][3], serde_json::json!([0.0, 0.0, 0.0, 1.0]));
    assert_eq!(cam["intrinsics"]["cx"], 31.5);
    for sub in ["rgb/000002.png", "depth_mm/000002.png", "depth_exr/000002.exr"] {
        assert!(dir.join(sub).is_file(), "{sub} missing");
    }
}

#[test]
fn bad_input_exits_with_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    for (rig, frames) in [("orbit", "0"), ("stereo", "3")] {
        let o = synth(rig, frames, "1", &out);
        assert_eq!(o.status.code(), Some(2), "{rig} --frames {frames}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("frames"));
    }
    assert_eq!(synth("moon", "2", "1", &out).status.code(), Some(2));
    let o = geloc(&["synth", "--rig", "orbit", "--width", "9000", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists(), "nothing is written for bad input");
}

#[test]
fn help_has_an_example() {
    let o = geloc(&["synth", "--help"]);
    assert!(o.status.success());
    let help = String::from_utf8(o.stdout).unwrap();
    assert!(help.contains("Example:") && help.contains("geloc synth --rig orbit"), "{help}");
    for rig in ["orbit", "indoor", "drive", "scattered", "walk", "stereo"] {
        assert!(help.contains(rig), "help does not list {rig}");
    }
}
