//! Fuzz target: `formats::npz::Npz` (zip of .npy) from memory, every member read. Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let l = common::limits();
    let cur = std::io::Cursor::new(data);
    if let Ok(mut z) = geloc_ingest::formats::npz::Npz::new(cur, std::path::Path::new("f.npz"), &l)
    {
        for k in z.keys().to_vec() {
            let _ = z.array(&k);
        }
    }
});
