//! Fuzz target: `formats::jgz::parse_jgz` (gzip JSON) as CO3D frame and sequence annotations. Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use geloc_ingest::formats::jgz::{parse_jgz, FrameAnnotation, SequenceAnnotation};
    let l = common::limits();
    let _ = parse_jgz::<Vec<FrameAnnotation>>(data, &l);
    let _ = parse_jgz::<Vec<SequenceAnnotation>>(data, &l);
});
