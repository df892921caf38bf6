//! `geloc shard inspect` and `geloc shard verify` on a real shard set: exit 0 when clean,
//! exit 1 listing each bad record when a record is corrupted, exit 1 for a truncated shard.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

use geloc_shard::sample::{demo_record, demo_schema};
use geloc_shard::{SetOptions, ShardReader, ShardSetWriter};

fn geloc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_geloc")).args(args).output().unwrap()
}

fn write_set(dir: &Path) -> geloc_shard::Manifest {
    let schema = demo_schema();
    let opts = SetOptions {
        prefix: "v".into(),
        target_shard_bytes: 5000,
        fsync: false,
        ..Default::default()
    };
    let mut w = ShardSetWriter::create(dir, &schema, opts).unwrap();
    for i in 0..20 {
        w.push(&demo_record(&schema, i, 300).unwrap()).unwrap();
    }
    w.finish().unwrap()
}

#[test]
fn verify_clean_then_corrupted_set() {
    let d = tempfile::tempdir().unwrap();
    let m = write_set(d.path());
    let dir = d.path().to_str().unwrap();
    let out = geloc(&["shard", "verify", dir]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stdout));
    assert!(String::from_utf8_lossy(&out.stdout).contains("20 records verified"));

    let inspect = geloc(&["shard", "inspect", dir]);
    assert_eq!(inspect.status.code(), Some(0));
    let text = String::from_utf8_lossy(&inspect.stdout);
    assert!(
        text.contains("records 20") && text.contains("depth") && text.contains("zstd:3"),
        "{text}"
    );

    // Corrupt records 1 and 3 of the second shard.
    let shard = d.path().join(&m.shards[1].file);
    let r = ShardReader::open(&shard).unwrap();
    let (e1, e3) = (r.entry(1).unwrap(), r.entry(3).unwrap());
    drop(r);
    let mut bytes = std::fs::read(&shard).unwrap();
    bytes[(e1.offset + 9) as usize] ^= 1;
    bytes[(e3.offset + e3.length - 1) as usize] ^= 0x80;
    std::fs::write(&shard, &bytes).unwrap();
    let out = geloc(&["shard", "verify", dir]);
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    let bad: Vec<&str> =
        text.lines().filter(|l| l.starts_with("BAD") && l.contains(" record ")).collect();
    assert_eq!(bad.len(), 2, "{text}");
    assert!(bad[0].contains(&m.shards[1].file) && bad[0].contains("record 1:"), "{text}");
    assert!(bad[1].contains("record 3:") && bad[1].contains("checksum mismatch"), "{text}");
    assert!(text.contains("xxh3"), "the manifest digest mismatch is reported too: {text}");

    // A single shard file: same listing.
    let out = geloc(&["shard", "verify", shard.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).lines().filter(|l| l.starts_with("BAD")).count(),
        2
    );

    // A truncated shard is a failed check, not a crash.
    std::fs::write(&shard, &bytes[..bytes.len() - 10]).unwrap();
    let out = geloc(&["shard", "verify", shard.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("truncated"));

    // A missing path is bad input.
    assert_eq!(geloc(&["shard", "verify", "/nonexistent/x.gshd"]).status.code(), Some(2));
}
