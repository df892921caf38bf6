//! `geloc synth --layout`: dispatch to the geloc-layouts writers, byte-identical reruns, the
//! layouts listed in the help and in the error for an unknown name, exit code 2 on bad input.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

fn geloc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_geloc")).args(args).output().unwrap()
}

fn layout(name: &str, out: &Path) -> Output {
    geloc(&[
        "synth",
        "--layout",
        name,
        "--scenes",
        "2",
        "--frames",
        "4",
        "--width",
        "48",
        "--height",
        "40",
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ])
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

#[test]
fn every_layout_writes_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let names: Vec<&str> = geloc_layouts_names();
    assert!(names.contains(&"co3d") && names.contains(&"megadepth"), "{names:?}");
    for name in names {
        let (a, b) = (tmp.path().join(format!("{name}_a")), tmp.path().join(format!("{name}_b")));
        let o = layout(name, &a);
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains(&format!("in the {name} layout")), "{stdout}");
        assert!(stdout.contains("wrote 2 scenes"), "{name}: {stdout}");
        assert!(layout(name, &b).status.success());
        let (fa, fb) = (files(&a), files(&b));
        assert!(fa.len() > 4, "{name}: {} files", fa.len());
        assert!(fa.iter().any(|(p, _)| p.starts_with("_geloc_ground_truth")), "{name}");
        assert!(fa == fb, "{name}: reruns differ");
    }
}

/// The names the help lists (parsed from `geloc synth --help`).
fn geloc_layouts_names() -> Vec<&'static str> {
    let o = geloc(&["synth", "--help"]);
    assert!(o.status.success());
    let help = String::from_utf8(o.stdout).unwrap();
    let section = help.split("Available layouts (--layout):").nth(1).expect("layout list in help");
    let names: Vec<String> =
        section.lines().filter_map(|l| l.split_whitespace().next()).map(String::from).collect();
    names.into_iter().map(|s| &*Box::leak(s.into_boxed_str())).collect()
}

#[test]
fn unknown_layout_lists_the_available_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o = layout("nope", &out);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown layout \"nope\"") && err.contains("co3d"), "{err}");
    assert!(!out.exists());
    // --rig and --layout together are a usage error; neither is one too.
    let o = geloc(&["synth", "--rig", "orbit", "--layout", "co3d", "--out", "y"]);
    assert_eq!(o.status.code(), Some(2));
    let o = geloc(&["synth", "--out", "y"]);
    assert_eq!(o.status.code(), Some(2));
    let o = geloc(&["synth", "--layout", "co3d", "--scenes", "0", "--out", "y"]);
    assert_eq!(o.status.code(), Some(2));
}
