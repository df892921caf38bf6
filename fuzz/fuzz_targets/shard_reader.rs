//! Fuzz target: any bytes opened as a shard and fully decoded must never panic, hang or
//! allocate beyond the limits (`geloc_shard::exercise_reader`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = geloc_shard::exercise_reader(data);
});
