//! `geloc-shard`: the one container format for the geloc view store and the training shards
//! (byte layout in docs/FORMAT.md).
//!
//! * [`schema`]: typed fields ([`Schema`], [`FieldSpec`], [`DType`], [`Compression`]) and
//!   the [`Limits`] that bound every declared length.
//! * [`record`]: record values ([`OwnedRecord`], [`RecordBuilder`], [`Element`]) and their
//!   encoding.
//! * [`encoded`]: encoding a record outside the writer ([`RecordEncoder`],
//!   [`EncodedRecord`]), e.g. on worker threads, for [`ShardSetWriter::push_encoded`].
//! * [`writer`]: one shard file ([`ShardWriter`]); [`set_writer`]: a directory of shards with
//!   rollover, crash-safe resumption and the manifest ([`ShardSetWriter`]).
//! * [`reader`]: the memory-mapped, validating reader ([`ShardReader`]) with
//!   [`VerifyPolicy`]; [`view`]: borrowed [`Record`] and [`FieldView`] accessors.
//! * [`merge`]: copy runs of records of several sets into one ([`merge::concat_runs`]),
//!   how partition outputs are merged byte-identically.
//! * [`sample`]: deterministic demo data for tests and benchmarks.
//! * [`hash`]: the format's XXH3-64 digests.
//! * [`manifest`]: the manifest, [`ShardSet`] (global ids, key lookup) and
//!   [`verify_manifest`].
//!
//! No input bytes make the reader panic: every offset and length is checked before use.
//!
//! # Example
//!
//! ```
//! use geloc_shard::{DType, FieldSpec, ReadOptions, RecordBuilder, Schema, SetOptions};
//! use geloc_shard::{ShardSet, ShardSetWriter, MANIFEST_NAME};
//!
//! # fn main() -> geloc_shard::Result<()> {
//! # let tmp = tempfile::tempdir().unwrap();
//! # let dir = tmp.path().join("views");
//! let schema = Schema::new("geloc-views", vec![
//!     FieldSpec::bytes("jpeg"),
//!     FieldSpec::array("depth", DType::F32, &[None, None]).zstd(3),
//!     FieldSpec::array("K", DType::F64, &[Some(4)]),
//! ])?;
//! let mut w = ShardSetWriter::create(&dir, &schema, SetOptions::default())?;
//! let mut b = RecordBuilder::new(&schema, "co3d/apple_001/000042");
//! b.bytes("jpeg", &[0xff, 0xd8, 0xff, 0xd9])?
//!     .array("depth", &[2, 3], &[1.0f32, 1.5, 2.0, 0.0, 0.0, 3.0])?
//!     .array("K", &[4], &[500.0f64, 500.0, 320.0, 240.0])?;
//! w.push(&b.build()?)?;
//! w.finish()?; // writes manifest.json: the commit point
//!
//! let set = ShardSet::open(dir.join(MANIFEST_NAME), ReadOptions::default())?;
//! let id = set.find_key("co3d/apple_001/000042").expect("key present");
//! let rec = set.get(id)?; // xxh3 verified
//! let depth = rec.field("depth")?;
//! assert_eq!(depth.shape(), &[2, 3]);
//! assert_eq!(depth.to_vec::<f32>()?[1], 1.5);
//! assert_eq!(&*rec.field("jpeg")?.bytes()?, &[0xff, 0xd8, 0xff, 0xd9]);
//! # Ok(())
//! # }
//! ```

pub mod encoded;
pub mod error;
pub mod format;
pub mod hash;
pub mod manifest;
pub mod merge;
pub mod reader;
pub mod record;
pub mod sample;
pub mod schema;
pub mod set_writer;
pub mod sink;
pub mod view;
pub mod writeback;
pub mod writer;

pub use encoded::{EncodedRecord, RecordEncoder};
pub use error::{Result, ShardError};
pub use manifest::{verify_manifest, Manifest, ManifestShard, Problem, ShardSet, MANIFEST_NAME};
pub use reader::{Batch, IndexEntry, ReadOptions, ShardReader, VerifyPolicy, VerifyReport};
pub use record::{Element, FieldValue, OwnedRecord, RecordBuilder};
pub use schema::{Compression, DType, FieldSpec, Limits, Schema};
pub use set_writer::{shard_file_name, SetOptions, ShardSetWriter};
pub use view::{FieldView, Record};
pub use writer::{ShardSummary, ShardWriter};

/// Open `bytes` as a shard and decode everything in it; used by the fuzz target and the
/// mutation test. Returns the number of records that decoded cleanly, or the open error.
pub fn exercise_reader(bytes: &[u8]) -> Result<u64> {
    let limits =
        Limits { max_field_bytes: 1 << 24, max_record_bytes: 1 << 24, ..Limits::default() };
    let opts = ReadOptions { limits, policy: VerifyPolicy::SkipAndCount };
    let r = ShardReader::from_bytes(bytes.to_vec(), "<fuzz>", opts)?;
    let mut ok = 0;
    for id in 0..r.len() {
        if let Ok(k) = r.key(id) {
            let _ = r.find_key(k);
        }
        if r.get(id).and_then(|rec| rec.to_owned()).is_ok() {
            ok += 1;
        }
    }
    let ids: Vec<u64> = (0..r.len()).rev().collect();
    let _ = r.read_batch(&ids);
    Ok(ok)
}
