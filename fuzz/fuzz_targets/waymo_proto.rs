//! Fuzz target: `formats::waymo_proto::decode_frame` (Waymo Frame protobuf) and the zlib matrix decoders. Any bytes must give `Ok` or `Err`, never a panic, a hang or an
//! allocation beyond [`common::limits`].
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use geloc_ingest::formats::waymo_proto;
    let l = common::limits();
    let _ = waymo_proto::decode_frame(data);
    let _ = waymo_proto::decompress_matrix_float(data, &l);
    let _ = waymo_proto::decompress_matrix_int32(data, &l);
});
