//! Fuzz target: `formats::npy::parse_npy` and every conversion of the parsed array. Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(a) = geloc_ingest::formats::npy::parse_npy(data, &common::limits()) {
        let _ = (a.to_f64(), a.to_f32(), a.to_i64(), a.to_strings());
        let _ = (a.field_f64("x"), a.field_i64("seq"), a.field_strings("scene"));
    }
});
