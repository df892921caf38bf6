//! Shared by the ingest fuzz targets: small allocation limits (a declared size beyond them
//! must be refused before allocating) and the panic policy.
#![allow(dead_code)]

use geloc_ingest::Limits;

/// Limits small enough that libFuzzer's RSS limit (2 GiB) catches any unbounded allocation.
pub fn limits() -> Limits {
    Limits {
        max_file_bytes: 16 << 20,
        max_array_bytes: 16 << 20,
        max_dim: 1 << 16,
        max_items: 1 << 20,
        max_record_bytes: 8 << 20,
    }
}

/// For parsers that contain third-party decoder panics (EXR, HDF5: `catch_unwind` turns them
/// into `Decode` errors): put the default panic hook back, so that a contained panic is not
/// reported as a crash. An uncontained panic still aborts (libfuzzer-sys catches the unwind
/// at the target boundary and aborts).
pub fn contained_panics_are_errors() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
    });
}

/// Text parsers see the input as (lossy) UTF-8.
pub fn text(data: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(data)
}

/// Write `data` to a per-process scratch file (for path-only readers) and return its path.
pub fn scratch(name: &str, data: &[u8]) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("geloc-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join(name);
    let _ = std::fs::write(&p, data);
    p
}
