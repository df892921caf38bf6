//! Early writeback of a shard file while it is being streamed.
//!
//! A durable shard is `fsync`ed once, when it is finished. Without help the kernel keeps
//! every byte written before that in the page cache (delayed allocation, dirty expiry after
//! ~30 s), so the final `fsync` of a 256 MiB shard waits for the whole file to reach the
//! disk while no record is being produced: on a 2-core machine writing at ~0.9 GB/s that is
//! ~0.3 s of idle cores per shard. [`Writeback`] instead asks the kernel to *start* writing
//! each [`WRITEBACK_CHUNK`] as soon as it has been handed over (`sync_file_range` with
//! `SYNC_FILE_RANGE_WRITE` on Linux: asynchronous, no durability promise, no wait for the
//! data), so the disk works while the next records are computed and the final `fsync` has
//! only the tail left. Durability is unchanged: it still comes from that `fsync`.
//!
//! On other systems, and when the call fails (e.g. a file system that does not support it),
//! it does nothing: the final `fsync` does all the work, as before. Durable shards written
//! with direct I/O ([`crate::sink`]) need none of this: their bytes go to the disk as they
//! are written.

use std::fs::File;

/// Bytes handed to the kernel between two writeback requests.
pub const WRITEBACK_CHUNK: u64 = 8 << 20;

/// Tracks how much of a file has been queued for writeback.
#[derive(Debug, Default)]
pub(crate) struct Writeback {
    /// Offset up to which writeback was requested.
    queued: u64,
    /// Set after a failed request: the file system does not support it, stop asking.
    disabled: bool,
}

impl Writeback {
    /// `written` bytes of `file` (from offset 0) are in the kernel: request writeback of the
    /// not yet queued part once it is at least [`WRITEBACK_CHUNK`] long.
    pub(crate) fn advance(&mut self, file: &File, written: u64) {
        if self.disabled || written < self.queued.saturating_add(WRITEBACK_CHUNK) {
            return;
        }
        if start_writeback(file, self.queued, written - self.queued) {
            self.queued = written;
        } else {
            self.disabled = true;
        }
    }

    /// Offset up to which writeback has been requested.
    #[cfg(test)]
    pub(crate) fn queued(&self) -> u64 {
        self.queued
    }
}

#[cfg(target_os = "linux")]
fn start_writeback(file: &File, offset: u64, len: u64) -> bool {
    use std::os::fd::AsRawFd;
    let (Ok(off), Ok(n)) = (i64::try_from(offset), i64::try_from(len)) else { return false };
    // SAFETY: `sync_file_range` reads no memory of this process; it takes a file descriptor
    // that `file` keeps open for the duration of the call, and two plain integers.
    #[allow(unsafe_code)]
    let rc =
        unsafe { libc::sync_file_range(file.as_raw_fd(), off, n, libc::SYNC_FILE_RANGE_WRITE) };
    rc == 0
}

#[cfg(not(target_os = "linux"))]
fn start_writeback(_file: &File, _offset: u64, _len: u64) -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn queues_whole_chunks_and_leaves_the_file_intact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        let mut f = File::create(&path).unwrap();
        let mut wb = Writeback::default();
        let block: Vec<u8> = (0..(1u32 << 20)).map(|i| (i % 251) as u8).collect();
        let mut written = 0u64;
        for i in 0..20u64 {
            f.write_all(&block).unwrap();
            written += block.len() as u64;
            wb.advance(&f, written);
            // Never ahead of what was handed over; on Linux never a whole chunk behind.
            assert!(wb.queued() <= written, "step {i}");
            if cfg!(target_os = "linux") {
                assert!(written - wb.queued() < WRITEBACK_CHUNK, "step {i}: {}", wb.queued());
            } else {
                assert_eq!(wb.queued(), 0);
            }
        }
        drop(f);
        let back = std::fs::read(&path).unwrap();
        assert_eq!(back.len() as u64, written);
        assert!(back.chunks(block.len()).all(|c| c == block.as_slice()));
    }

    #[test]
    fn a_failed_request_disables_it() {
        // A read-only descriptor of a pipe-like file: sync_file_range on /dev/null fails
        // (ESPIPE/EINVAL), which must turn the writeback off, not error.
        let f = File::open("/dev/null").unwrap();
        let mut wb = Writeback::default();
        wb.advance(&f, 2 * WRITEBACK_CHUNK);
        assert_eq!(wb.queued(), 0);
        assert!(wb.disabled || !cfg!(target_os = "linux"));
    }

    #[test]
    fn a_durable_shard_is_byte_identical_to_an_unsynced_one() {
        use crate::schema::{FieldSpec, Limits, Schema};
        use crate::sink::Want;
        use crate::writer::ShardWriter;
        use crate::RecordBuilder;
        // 24 records of 1 MiB: three writeback requests while a buffered durable shard
        // streams; the direct-I/O shard queues none and is the same file.
        let schema = Schema::new("wb-test", vec![FieldSpec::bytes("blob")]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut files = Vec::new();
        for (fsync, want) in [(true, Want::Writeback), (true, Want::Direct), (false, Want::Plain)] {
            let path = dir.path().join(format!("s-{want:?}.gshd"));
            let mut w =
                ShardWriter::create_with(&path, &schema, Limits::default(), fsync, want).unwrap();
            for i in 0..24u32 {
                let blob: Vec<u8> =
                    (0..(1u32 << 20)).map(|j| (j.wrapping_mul(i + 7) >> 3) as u8).collect();
                let mut b = RecordBuilder::new(&schema, format!("k/{i:03}"));
                b.bytes("blob", &blob).unwrap();
                w.push(&b.build().unwrap()).unwrap();
            }
            let queued = w.writeback_queued();
            if want == Want::Writeback && cfg!(target_os = "linux") {
                assert!(queued >= 2 * WRITEBACK_CHUNK, "durable writer queued only {queued} bytes");
            } else if want != Want::Direct || w.is_direct() {
                assert_eq!(queued, 0, "{want:?}");
            }
            let summary = w.finish().unwrap();
            files.push((std::fs::read(&path).unwrap(), summary.xxh3));
        }
        assert!(files[0].0.len() > 3 * WRITEBACK_CHUNK as usize);
        assert_eq!(files[0], files[1]);
        assert_eq!(files[0], files[2]);
    }
}
