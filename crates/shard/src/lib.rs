//! `geloc-shard`: the one container format for the geloc view store and the training shards
//! (byte layout in docs/FORMAT.md).
//!
//! * [`schema`]: typed fields ([`Schema`], [`FieldSpec`], [`DType`], [`Compression`]) and
//!   the [`Limits`] that bound every declared length.
//! * [`record`]: record values ([`OwnedRecord`], [`RecordBuilder`], [`Element`]) and their
//!   encoding.
//! * [`writer`]: one shard file ([`ShardWriter`]); [`set_writer`]: a directory of shards with
//!   rollover, crash-safe resumption and the manifest ([`ShardSetWriter`]).
//! * [`reader`]: the memory-mapped, validating reader ([`ShardReader`]) with
//!   [`VerifyPolicy`]; [`view`]: borrowed [`Record`] and [`FieldView`] accessors.
//! * [`sample`]: deterministic demo data for tests and benchmarks.
//! * [`manifest`]: the manifest, [`ShardSet`] (global ids, key lookup) and
//!   [`verify_manifest`].
//!
//! No input bytes make the reader panic: every offset and length is checked before use.

pub mod error;
pub mod format;
pub mod manifest;
pub mod reader;
pub mod record;
pub mod sample;
pub mod schema;
pub mod set_writer;
pub mod view;
pub mod writer;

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
