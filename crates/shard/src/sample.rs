//! Deterministic demo data (a schema using every dtype, and records derived from an index by
//! a fixed hash) for tests, benchmarks, the crash test and the Python reader test.

use crate::error::Result;
use crate::record::{OwnedRecord, RecordBuilder};
use crate::schema::{DType, FieldSpec, Schema};

/// SplitMix64: the `i`-th value of a fixed pseudo-random sequence.
pub fn splitmix64(i: u64) -> u64 {
    let mut z = i.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// `n` deterministic bytes seeded by `seed`.
pub fn bytes(seed: u64, n: usize) -> Vec<u8> {
    (0..n as u64)
        .map(|i| {
            splitmix64(seed ^ (i / 8).wrapping_mul(0x1234_5678_9abc)).to_le_bytes()
                [(i % 8) as usize]
        })
        .collect()
}

/// A schema with a field of every dtype, fixed and variable shapes, and zstd fields.
pub fn demo_schema() -> Schema {
    let f = |n: &str, d: DType, s: &[Option<u32>]| FieldSpec::array(n, d, s);
    Schema {
        name: "geloc-demo".into(),
        fields: vec![
            FieldSpec::bytes("rgb"),
            f("depth", DType::F32, &[None, None]).zstd(3),
            f("K", DType::F64, &[Some(4)]),
            f("world_from_cam", DType::F64, &[Some(4), Some(4)]),
            f("pts", DType::F16, &[None, None, Some(3)]).zstd(1),
            f("valid", DType::U8, &[None, None]),
            f("frame", DType::U32, &[]),
            f("flags", DType::U16, &[]),
            f("ids", DType::I64, &[Some(2)]),
            f("offsets", DType::I32, &[None]),
            f("small", DType::I8, &[Some(3)]),
            f("deltas", DType::I16, &[Some(2)]),
            f("uid", DType::U64, &[]),
            FieldSpec::utf8("name"),
        ],
    }
}

/// The key of demo record `i`: `demo/sceneSSS/frameFFFFF` (4 frames per scene, keys sort in
/// a different order than ids because scenes are numbered backwards).
pub fn demo_key(i: u64) -> String {
    format!("demo/scene{:03}/frame{:05}", 999 - i / 4, i % 4)
}

/// Demo record `i` (of a few KB when `rgb_len` is small) for [`demo_schema`].
pub fn demo_record(schema: &Schema, i: u64, rgb_len: usize) -> Result<OwnedRecord> {
    let r = |k: u64| splitmix64(i * 1000 + k);
    let (h, w) = (1 + (r(1) % 6) as u32, 1 + (r(2) % 7) as u32);
    let n = (h * w) as usize;
    let depth: Vec<f32> = (0..n).map(|j| (r(10 + j as u64) % 10_000) as f32 * 0.001).collect();
    let pts: Vec<half::f16> = (0..n * 3)
        .map(|j| half::f16::from_f32((r(500 + j as u64) % 2000) as f32 * 0.01 - 10.0))
        .collect();
    let valid: Vec<u8> = depth.iter().map(|&d| u8::from(d > 1.0)).collect();
    let k = [500.0 + i as f64, 501.5, 320.25, 240.125];
    let pose: Vec<f64> = (0..16).map(|j| (r(900 + j) % 1000) as f64 / 999.0 - 0.5).collect();
    let nofs = (r(3) % 4) as u32;
    let offsets: Vec<i32> = (0..nofs).map(|j| r(950 + u64::from(j)) as i32).collect();
    let mut b = RecordBuilder::new(schema, demo_key(i));
    b.bytes("rgb", &bytes(r(4), rgb_len + (r(5) % 16) as usize))?
        .array("depth", &[h, w], &depth)?
        .array("K", &[4], &k)?
        .array("world_from_cam", &[4, 4], &pose)?
        .array("pts", &[h, w, 3], &pts)?
        .array("valid", &[h, w], &valid)?
        .array("frame", &[], &[i as u32])?
        .array("flags", &[], &[(r(6) & 0xffff) as u16])?
        .array("ids", &[2], &[i as i64, -(i as i64) - 1])?
        .array("offsets", &[nofs], &offsets)?
        .array("small", &[3], &[-128i8, 0, 127])?
        .array("deltas", &[2], &[i16::MIN, i16::MAX])?
        .array("uid", &[], &[r(7)])?
        .utf8("name", &format!("frame {i} ✓ ü"))?;
    b.build()
}
