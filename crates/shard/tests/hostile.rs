//! Hostile bytes: seeded random mutations of a real shard never panic the reader, and any
//! change is detected. Mutations of the metadata that re-seal the digests (so that they get
//! past the checksums) reach the structural checks, which must fail cleanly too.
//! (The cargo-fuzz target in fuzz/ runs the same entry point, coverage-guided.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use geloc_shard::sample::{demo_record, demo_schema, splitmix64};
use geloc_shard::{exercise_reader, ShardWriter};
use xxhash_rust::xxh3::{xxh3_64, Xxh3};

fn demo_shard() -> Vec<u8> {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("h.gshd");
    let schema = demo_schema();
    let mut w = ShardWriter::create(&p, &schema, Default::default()).unwrap();
    for i in 0..6 {
        w.push(&demo_record(&schema, i, 40).unwrap()).unwrap();
    }
    w.finish().unwrap();
    std::fs::read(p).unwrap()
}

fn u64_at(b: &[u8], off: usize) -> u64 {
    u64::from_le_bytes(b[off..off + 8].try_into().unwrap())
}

/// Recompute header checksum, record checksums and the metadata digest after a mutation.
fn reseal(b: &mut [u8]) {
    let n = b.len();
    let h = xxh3_64(&b[..56]);
    b[56..64].copy_from_slice(&h.to_le_bytes());
    let data_offset = u64_at(b, 40) as usize;
    let index_offset = u64_at(b, n - 56) as usize;
    let count = u64_at(b, n - 64) as usize;
    for i in 0..count.min(n / 40) {
        let Some(e) = index_offset.checked_add(40 * i).filter(|&e| e <= n.saturating_sub(40))
        else {
            break;
        };
        let (off, len) = (u64_at(b, e) as usize, u64_at(b, e + 8) as usize);
        if let Some(rec) = off.checked_add(len).filter(|&end| end <= n).map(|end| &b[off..end]) {
            let x = xxh3_64(rec);
            b[e + 16..e + 24].copy_from_slice(&x.to_le_bytes());
        }
    }
    if data_offset <= n && index_offset <= n - 16 {
        let mut d = Xxh3::new();
        d.update(&b[..data_offset]);
        d.update(&b[index_offset..n - 16]);
        let x = d.digest();
        b[n - 16..n - 8].copy_from_slice(&x.to_le_bytes());
    }
}

#[test]
fn random_mutations_are_detected_without_panics() {
    let g = demo_shard();
    let total = exercise_reader(&g).unwrap();
    assert_eq!(total, 6);
    for seed in 0..3000u64 {
        let r = |k: u64| splitmix64(seed * 16 + k);
        let mut m = g.clone();
        match r(0) % 4 {
            0 => {
                for k in 0..1 + r(1) % 4 {
                    let off = (r(2 + k) % m.len() as u64) as usize;
                    m[off] = r(8 + k) as u8;
                }
            }
            1 => m.truncate((r(1) % m.len() as u64) as usize),
            2 => {
                let off = (r(1) % m.len() as u64) as usize;
                m.insert(off, r(2) as u8);
            }
            _ => {
                let off = (r(1) % (m.len() as u64 - 8)) as usize;
                m[off..off + 8].copy_from_slice(&r(2).to_le_bytes());
            }
        }
        let out = exercise_reader(&m);
        if m != g {
            assert!(!matches!(out, Ok(n) if n == total), "seed {seed}: mutation not detected");
        }
    }
}

#[test]
fn resealed_metadata_mutations_fail_cleanly() {
    let g = demo_shard();
    let n = g.len();
    let index_offset = u64_at(&g, n - 56) as usize;
    let mut opened = 0;
    for seed in 0..3000u64 {
        let r = |k: u64| splitmix64(0xabc ^ (seed * 16 + k));
        let mut m = g.clone();
        // Target the schema, the index / order / keys, the record directories or the footer.
        let (lo, hi) = match r(0) % 4 {
            0 => (64, u64_at(&g, 40) as usize),
            1 => (index_offset, n - 16),
            2 => (u64_at(&g, 40) as usize, index_offset),
            _ => (n - 64, n - 16),
        };
        for k in 0..1 + r(1) % 3 {
            let off = lo + (r(2 + k) % (hi - lo) as u64) as usize;
            m[off] = if r(9) % 2 == 0 { r(10 + k) as u8 } else { m[off] ^ (1 << (r(10 + k) % 8)) };
        }
        if r(14) % 2 == 0 {
            let off = lo + (r(15) % (hi - lo) as u64) as usize;
            let v = [0u64, 1, 7, 8, u64::MAX, u64::MAX / 2, 1 << 40, g.len() as u64]
                [(r(16) % 8) as usize];
            let end = (off + 8).min(hi);
            m[off..end].copy_from_slice(&v.to_le_bytes()[..end - off]);
        }
        reseal(&mut m);
        if exercise_reader(&m).is_ok() {
            opened += 1;
        }
    }
    // Some mutations (e.g. a key byte kept in order) still give a valid shard; most do not.
    assert!(opened < 3000, "structural checks never fired");
}
