//! Allocator settings of an ingest process ([`tune_allocator`]), called by the programs that
//! run ingest (`geloc ingest`, the benchmark drivers) before any work; a library user decides
//! for their own process.
//!
//! Ingest moves MB-sized buffers (decoded images, depth maps, compressed records) from the
//! worker threads to the writing thread, which frees them. With glibc's defaults, blocks of
//! that size start out as `mmap`s and the free memory at the top of each heap is handed back
//! to the kernel early, so buffer after buffer is faulted in afresh, and how often depends on
//! the order in which threads happen to free: 22,000 to 53,000 page faults for the same 256
//! WildRGB-D views (640 x 480), 112-169 ms of system time. With allocations below 32 MiB
//! always taken from the heap and up to 64 MiB of free heap top kept per arena, the same run
//! takes 3,800-4,000 page faults and 49-76 ms of system time; its peak resident size goes from
//! 31 to 33 MB. The kept memory is bounded (64 MiB per malloc arena, which glibc caps at eight
//! per core) and is reused by the next buffers.

/// Largest allocation served from the heap instead of its own `mmap` (bytes).
pub const MMAP_THRESHOLD: usize = 32 << 20;
/// Free memory at the top of a heap that is kept rather than returned to the kernel (bytes).
pub const TRIM_THRESHOLD: usize = 64 << 20;

/// Applies [`MMAP_THRESHOLD`] and [`TRIM_THRESHOLD`] to this process's allocator (glibc on
/// Linux; elsewhere nothing). Returns whether both were applied. Values already set through
/// `GLIBC_TUNABLES` are replaced.
pub fn tune_allocator() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let set = |param: libc::c_int, value: usize| {
            let Ok(v) = libc::c_int::try_from(value) else { return false };
            // SAFETY: `mallopt` only sets an allocator parameter; it takes two integers and
            // touches no memory of the caller. It returns 1 on success.
            #[allow(unsafe_code)]
            let ok = unsafe { libc::mallopt(param, v) };
            ok == 1
        };
        set(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) & set(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn settings_apply_on_glibc() {
        let applied = super::tune_allocator();
        assert_eq!(applied, cfg!(all(target_os = "linux", target_env = "gnu")));
        // Allocation still works across the threshold after the change.
        let v = vec![7u8; super::MMAP_THRESHOLD + 1];
        assert_eq!(v[super::MMAP_THRESHOLD], 7);
    }
}
