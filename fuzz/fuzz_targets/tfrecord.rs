//! Fuzz target: `formats::tfrecord::TfRecordReader` (framing and both CRCs) over in-memory bytes. Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let l = common::limits();
    let r =
        geloc_ingest::formats::tfrecord::TfRecordReader::new(data, std::path::Path::new("f"), &l);
    for rec in r.take(10_000) {
        let _ = rec;
    }
});
