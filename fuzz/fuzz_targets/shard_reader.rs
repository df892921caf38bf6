//! Fuzz target: any bytes opened as a shard and fully decoded must never panic, hang or
//! allocate beyond the limits (`geloc_shard::exercise_reader`). Each input is tried as is
//! and once more with its header checksum, record checksums and metadata digest recomputed,
//! so that mutations reach the structural checks behind the checksums.
#![no_main]

use libfuzzer_sys::fuzz_target;
use xxhash_rust::xxh3::{xxh3_64, Xxh3};

fn u64_at(b: &[u8], off: usize) -> Option<usize> {
    let s = b.get(off..off.checked_add(8)?)?;
    usize::try_from(u64::from_le_bytes(s.try_into().ok()?)).ok()
}

fn put(b: &mut [u8], off: usize, v: u64) {
    if let Some(s) = b.get_mut(off..off.saturating_add(8)) {
        s.copy_from_slice(&v.to_le_bytes());
    }
}

/// Recompute every checksum the format defines, wherever the declared offsets allow it.
fn reseal(b: &mut [u8]) -> Option<()> {
    let n = b.len();
    if n < 128 {
        return None;
    }
    let h = xxh3_64(&b[..56]);
    put(b, 56, h);
    let data_offset = u64_at(b, 40)?;
    let count = u64_at(b, n - 64)?;
    let index_offset = u64_at(b, n - 56)?;
    for i in 0..count.min(n / 40) {
        let e = index_offset.checked_add(40 * i)?;
        let (off, len) = (u64_at(b, e)?, u64_at(b, e + 8)?);
        let x = xxh3_64(b.get(off..off.checked_add(len)?)?);
        put(b, e + 16, x);
    }
    let mut d = Xxh3::new();
    d.update(b.get(..data_offset)?);
    d.update(b.get(index_offset..n - 16)?);
    let x = d.digest();
    put(b, n - 16, x);
    Some(())
}

fuzz_target!(|data: &[u8]| {
    let _ = geloc_shard::exercise_reader(data);
    let mut sealed = data.to_vec();
    if reseal(&mut sealed).is_some() {
        let _ = geloc_shard::exercise_reader(&sealed);
    }
});
