//! Where a shard file's bytes go while it is written: direct I/O for durable shards on
//! Linux, the page cache otherwise.
//!
//! A durable shard (`fsync` on, as every `geloc ingest` run writes) is streamed with
//! `O_DIRECT` through a [`STAGING`]-byte buffer aligned to [`ALIGN`] bytes: the disk reads
//! the staging buffer itself, so the kernel neither copies the bytes into the page cache nor
//! has to find fresh page-cache pages for them (on this project's 2-core VM that copy was 10-25%
//! of StaticThings3D's ingest CPU time, and the slowest, most variable part of it), and
//! terabytes of shards do not push everything else out of the cache. The last partial block
//! goes through an ordinary descriptor; durability still comes from the writer's final
//! `fsync`.
//!
//! Everything else is buffered: non-durable writers (tests, `--no-fsync` style tools),
//! other systems, file systems that refuse `O_DIRECT` (e.g. tmpfs refuses the open; a
//! device whose blocks are larger than [`ALIGN`] refuses the first write: both with
//! `EINVAL`, and the writer then goes on buffered from where it was, losing nothing), and
//! every run with `GELOC_DIRECT_IO=off`. A durable buffered file asks the kernel to start
//! writeback as it grows ([`crate::writeback`]). The bytes of the file never depend on the
//! path taken.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Result, ShardError};
use crate::writeback::Writeback;

/// Alignment of direct-I/O buffers, offsets and lengths (the largest logical block size of
/// common disks).
pub const ALIGN: usize = 4096;
/// Bytes staged per direct write (a multiple of [`ALIGN`]).
pub const STAGING: usize = 4 << 20;
/// Capacity of the buffered mode's buffer, and the largest piece the shard writer hands over
/// at a time: a piece of this size bypasses the buffer (no extra copy), and fits a core's L2
/// cache for the hash that follows.
pub const PIECE: usize = 256 << 10;

/// Whether durable files may use direct I/O: not when `GELOC_DIRECT_IO=off` (read once).
fn direct_allowed() -> bool {
    static ALLOWED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ALLOWED.get_or_init(|| {
        !std::env::var("GELOC_DIRECT_IO").is_ok_and(|v| v.eq_ignore_ascii_case("off"))
    })
}

/// The open file being written, in one of the two modes.
pub(crate) struct Sink {
    path: PathBuf,
    mode: Mode,
}

enum Mode {
    Buffered {
        out: BufWriter<File>,
        /// Bytes handed to `out` (including what the file held when it was opened).
        accepted: u64,
        writeback: Option<Writeback>,
    },
    Direct(Direct),
}

struct Direct {
    file: File,
    /// `STAGING + ALIGN` bytes; the staging area is `buf[start..start + STAGING]`.
    buf: Vec<u8>,
    start: usize,
    /// Bytes staged and not yet written.
    fill: usize,
    /// Bytes written to the file (a multiple of [`ALIGN`]).
    written: u64,
    /// Tests: the next direct write fails as a file system refusing it would (`EINVAL`).
    #[cfg(test)]
    refuse_next: bool,
}

/// How a sink is opened; [`Sink::create`] picks it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Want {
    /// Buffered, no writeback requests.
    Plain,
    /// Buffered with early writeback (durable, direct I/O not wanted or not possible).
    Writeback,
    /// Direct I/O if the file system takes it, else [`Want::Writeback`].
    Direct,
}

impl Want {
    /// What a writer with this durability uses.
    pub(crate) fn for_durable(durable: bool) -> Self {
        match (durable, direct_allowed()) {
            (false, _) => Want::Plain,
            (true, true) if cfg!(target_os = "linux") => Want::Direct,
            (true, _) => Want::Writeback,
        }
    }
}

fn is_einval(e: &std::io::Error) -> bool {
    e.raw_os_error() == Some(libc::EINVAL)
}

fn buffered(file: File, at: u64, writeback: bool) -> Mode {
    Mode::Buffered {
        out: BufWriter::with_capacity(PIECE, file),
        accepted: at,
        writeback: writeback.then(Writeback::default),
    }
}

impl Sink {
    /// Creates (truncates) `path`.
    pub(crate) fn create(path: &Path, want: Want) -> Result<Self> {
        let io = |e| ShardError::io(path, e);
        let mode = match want {
            Want::Plain | Want::Writeback => {
                buffered(File::create(path).map_err(io)?, 0, want == Want::Writeback)
            }
            Want::Direct => match open_direct(path) {
                Ok(file) => {
                    let buf = vec![0u8; STAGING + ALIGN];
                    let start = buf.as_ptr().align_offset(ALIGN);
                    if start < ALIGN {
                        Mode::Direct(Direct {
                            file,
                            buf,
                            start,
                            fill: 0,
                            written: 0,
                            #[cfg(test)]
                            refuse_next: false,
                        })
                    } else {
                        buffered(File::create(path).map_err(io)?, 0, true)
                    }
                }
                Err(e) if is_einval(&e) => buffered(File::create(path).map_err(io)?, 0, true),
                Err(e) => return Err(io(e)),
            },
        };
        Ok(Sink { path: path.to_path_buf(), mode })
    }

    /// Whether the file is being written with direct I/O.
    #[cfg(test)]
    pub(crate) fn is_direct(&self) -> bool {
        matches!(self.mode, Mode::Direct(_))
    }

    /// Offset up to which early writeback was requested (0 without writeback).
    #[cfg(test)]
    pub(crate) fn writeback_queued(&self) -> u64 {
        match &self.mode {
            Mode::Buffered { writeback: Some(wb), .. } => wb.queued(),
            _ => 0,
        }
    }

    /// Appends `b`.
    pub(crate) fn write_all(&mut self, mut b: &[u8]) -> Result<()> {
        loop {
            match &mut self.mode {
                Mode::Buffered { out, accepted, writeback } => {
                    out.write_all(b).map_err(|e| ShardError::io(&self.path, e))?;
                    *accepted += b.len() as u64;
                    if let Some(wb) = writeback {
                        // What is not in the BufWriter's buffer has been handed to the kernel.
                        let in_kernel = *accepted - out.buffer().len() as u64;
                        wb.advance(out.get_ref(), in_kernel);
                    }
                    return Ok(());
                }
                Mode::Direct(d) => {
                    let k = (STAGING - d.fill).min(b.len());
                    let (now, rest) = b.split_at(k);
                    let at = d.start + d.fill;
                    d.buf[at..at + k].copy_from_slice(now);
                    d.fill += k;
                    b = rest;
                    if d.fill < STAGING {
                        return Ok(()); // all of `b` is staged
                    }
                }
            }
            // The staging buffer is full (if the write falls back, the loop goes on buffered).
            self.flush_direct(STAGING)?;
        }
    }

    /// Writes the first `n` staged bytes (`n` a multiple of [`ALIGN`]) with direct I/O; on
    /// `EINVAL` switches to buffered writing at the same offset and hands it every staged
    /// byte.
    fn flush_direct(&mut self, n: usize) -> Result<()> {
        let Mode::Direct(d) = &mut self.mode else { return Ok(()) };
        #[cfg(test)]
        let refused = std::mem::take(&mut d.refuse_next);
        #[cfg(not(test))]
        let refused = false;
        let r = if refused {
            Err(std::io::Error::from_raw_os_error(libc::EINVAL))
        } else {
            d.file.write_all(&d.buf[d.start..d.start + n])
        };
        match r {
            Ok(()) => {
                d.written += n as u64;
                d.buf.copy_within(d.start + n..d.start + d.fill, d.start);
                d.fill -= n;
                Ok(())
            }
            Err(e) if is_einval(&e) => {
                let staged = d.buf[d.start..d.start + d.fill].to_vec();
                let file = reopen_at(&self.path, d.written)?;
                self.mode = buffered(file, d.written, true);
                self.write_all(&staged)
            }
            Err(e) => Err(ShardError::io(&self.path, e)),
        }
    }

    /// Hands every byte to the kernel and returns the file (for the caller's fsync).
    pub(crate) fn finish(mut self) -> Result<File> {
        if let Mode::Direct(d) = &self.mode {
            let full = d.fill / ALIGN * ALIGN;
            if full > 0 {
                self.flush_direct(full)?;
            }
        }
        match self.mode {
            Mode::Buffered { out, .. } => {
                out.into_inner().map_err(|e| ShardError::io(&self.path, e.into_error()))
            }
            Mode::Direct(d) => {
                // The tail (less than one block) through an ordinary descriptor.
                let mut file = reopen_at(&self.path, d.written)?;
                file.write_all(&d.buf[d.start..d.start + d.fill])
                    .map_err(|e| ShardError::io(&self.path, e))?;
                Ok(file)
            }
        }
    }
}

#[cfg(target_os = "linux")]
fn open_direct(path: &Path) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .custom_flags(libc::O_DIRECT)
        .open(path)
}

#[cfg(not(target_os = "linux"))]
fn open_direct(path: &Path) -> std::io::Result<File> {
    // `Want::Direct` is never chosen off Linux; refuse like a file system without it.
    let _ = path;
    Err(std::io::Error::from_raw_os_error(libc::EINVAL))
}

/// `path` opened for ordinary writing, positioned at `offset`.
fn reopen_at(path: &Path, offset: u64) -> Result<File> {
    let io = |e| ShardError::io(path, e);
    let mut f = OpenOptions::new().write(true).open(path).map_err(io)?;
    f.seek(SeekFrom::Start(offset)).map_err(io)?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(n: usize, seed: u64) -> Vec<u8> {
        let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x as u8
            })
            .collect()
    }

    /// Writes `pieces` through a sink of `want` and returns the file's bytes.
    fn through(want: Want, pieces: &[Vec<u8>]) -> Vec<u8> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.bin");
        let mut s = Sink::create(&path, want).unwrap();
        for p in pieces {
            s.write_all(p).unwrap();
        }
        let file = s.finish().unwrap();
        file.sync_all().unwrap();
        drop(file);
        std::fs::read(&path).unwrap()
    }

    #[test]
    fn every_mode_writes_the_same_bytes() {
        // Empty; under a block; exactly one block; a staging buffer and a bit; pieces that
        // straddle staging boundaries; one piece larger than two staging buffers.
        let cases: Vec<Vec<Vec<u8>>> = vec![
            vec![],
            vec![bytes(100, 1)],
            vec![bytes(ALIGN, 2)],
            vec![bytes(STAGING, 3), bytes(17, 4)],
            (0..7).map(|i| bytes(STAGING / 3 + 4099 * i, 5 + i as u64)).collect(),
            vec![bytes(5, 9), bytes(2 * STAGING + 123, 10), bytes(ALIGN - 5, 11)],
        ];
        for pieces in &cases {
            let want: Vec<u8> = pieces.concat();
            for mode in [Want::Plain, Want::Writeback, Want::Direct] {
                let got = through(mode, pieces);
                assert!(got == want, "{mode:?}: {} bytes, expected {}", got.len(), want.len());
            }
        }
    }

    #[test]
    fn direct_is_used_where_the_file_system_takes_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.bin");
        let s = Sink::create(&path, Want::Direct).unwrap();
        // An independent probe of the temporary directory's file system.
        #[cfg(target_os = "linux")]
        let takes_it = {
            use std::os::unix::fs::OpenOptionsExt;
            let probe = dir.path().join("probe");
            OpenOptions::new().write(true).create(true).custom_flags(libc::O_DIRECT).open(probe)
        }
        .is_ok();
        #[cfg(not(target_os = "linux"))]
        let takes_it = false;
        assert_eq!(s.is_direct(), takes_it);
        assert!(!Sink::create(&dir.path().join("g.bin"), Want::Plain).unwrap().is_direct());
        assert!(!Sink::create(&dir.path().join("h.bin"), Want::Writeback).unwrap().is_direct());
    }

    #[test]
    fn a_refused_direct_write_goes_on_buffered_and_keeps_every_byte() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.bin");
        // Refused when the staging buffer fills (in `write_all`), or with the tail's whole
        // blocks (in `finish`).
        for (b_len, in_finish) in [(STAGING + 3 * ALIGN + 7, false), (3 * ALIGN + 7, true)] {
            let mut s = Sink::create(&path, Want::Direct).unwrap();
            if !s.is_direct() {
                return; // this file system has no direct I/O to fall back from
            }
            let a = bytes(STAGING + 1000, 1);
            let b = bytes(b_len, 2);
            s.write_all(&a).unwrap();
            let Mode::Direct(d) = &mut s.mode else { panic!("still direct") };
            assert_eq!((d.written, d.fill), (STAGING as u64, 1000));
            d.refuse_next = true;
            s.write_all(&b).unwrap();
            assert_eq!(s.is_direct(), in_finish);
            s.finish().unwrap().sync_all().unwrap();
            let got = std::fs::read(&path).unwrap();
            assert!(got == [a, b].concat(), "refused in finish: {in_finish}");
        }
    }
}
