//! Fuzz target: `formats::hdf5::read_megadepth_depth` and `root_datasets` on a scratch file (decoder panics are contained). Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    common::contained_panics_are_errors();
    let l = common::limits();
    let p = common::scratch("in.h5", data);
    let _ = geloc_ingest::formats::hdf5::read_megadepth_depth(&p, &l);
    let _ = geloc_ingest::formats::hdf5::root_datasets(&p, &l);
});
