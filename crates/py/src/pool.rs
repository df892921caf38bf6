//! Recycled output buffers: a large numpy array handed to Python owns its memory through a
//! [`Recycled`] base object; when Python frees the array (and every view of it), the buffer
//! goes back to a per-process pool instead of to the allocator, and the next read that
//! needs a buffer of the same element type and length takes it from there.
//!
//! Why: a fresh multi-megabyte allocation is a fresh `mmap` whose pages the kernel faults in
//! and zeroes on first write (a batch of 32 pairs at 512x384 delivers ~150 MB of float32
//! images); a recycled buffer is already mapped. Semantics are unchanged: an array returned
//! to Python is never written again by geloc while it (or a view of it) is alive; its memory
//! is reused only after Python has freed it.
//!
//! Bounds: only buffers of at least [`MIN_POOLED_BYTES`] are pooled; the pool keeps at most
//! `GELOC_POOL_MB` MiB (default [`DEFAULT_POOL_MB`]; 0 disables pooling) of free buffers,
//! dropping the oldest first. Fork safety: the pool is only touched with the GIL held (taking
//! a buffer before a read releases the GIL, returning one from a Python object's
//! deallocation), so no other thread holds its lock when the process forks; a child (new
//! pid) starts with an empty pool rather than writing into pages it shares copy-on-write
//! with its parent.

use std::sync::{Mutex, OnceLock};

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{Element, PyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Buffers smaller than this are plain allocations (numpy arrays owning a `Vec`).
pub const MIN_POOLED_BYTES: usize = 256 * 1024;
/// Default bound of the free buffers kept, in MiB (`GELOC_POOL_MB` overrides it).
pub const DEFAULT_POOL_MB: usize = 512;

/// A buffer of one of the pooled element types.
#[derive(Debug)]
pub enum Buf {
    /// Bytes (images, masks).
    U8(Vec<u8>),
    /// float32 (normalised images, points).
    F32(Vec<f32>),
}

impl Buf {
    /// Allocated bytes.
    fn bytes(&self) -> usize {
        match self {
            Buf::U8(v) => v.capacity(),
            Buf::F32(v) => 4 * v.capacity(),
        }
    }
}

/// Whether a free buffer of `capacity` elements serves a request for `len`: any larger one
/// does (the smallest is taken), so batches of different sizes share buffers and the pool
/// holds about as many buffers as there are batches alive at once, not one per batch size.
fn fits(capacity: usize, len: usize) -> bool {
    capacity >= len
}

/// Element types the pool recycles.
pub trait Pooled: Element + Copy + Default + Send + Sync + 'static {
    /// Wrap a buffer of this type.
    fn wrap(v: Vec<Self>) -> Buf;
    /// The capacity of `b` if it has this type.
    fn capacity_of(b: &Buf) -> Option<usize>;
    /// The buffer if it has this type, else `b` back.
    fn unwrap(b: Buf) -> Result<Vec<Self>, Buf>;
    /// The owned array of an owner of this type.
    fn owned(o: &Owner) -> Option<&ArrayD<Self>>;
    /// An owner of an array of this type.
    fn owner(a: ArrayD<Self>) -> Owner;
}

/// The array a [`Recycled`] object owns.
#[derive(Debug)]
pub enum Owner {
    /// A u8 array.
    U8(ArrayD<u8>),
    /// A float32 array.
    F32(ArrayD<f32>),
    /// Moved out (during deallocation).
    Gone,
}

impl Pooled for u8 {
    fn wrap(v: Vec<Self>) -> Buf {
        Buf::U8(v)
    }
    fn capacity_of(b: &Buf) -> Option<usize> {
        match b {
            Buf::U8(v) => Some(v.capacity()),
            Buf::F32(_) => None,
        }
    }
    fn unwrap(b: Buf) -> Result<Vec<Self>, Buf> {
        match b {
            Buf::U8(v) => Ok(v),
            other => Err(other),
        }
    }
    fn owned(o: &Owner) -> Option<&ArrayD<Self>> {
        match o {
            Owner::U8(a) => Some(a),
            _ => None,
        }
    }
    fn owner(a: ArrayD<Self>) -> Owner {
        Owner::U8(a)
    }
}

impl Pooled for f32 {
    fn wrap(v: Vec<Self>) -> Buf {
        Buf::F32(v)
    }
    fn capacity_of(b: &Buf) -> Option<usize> {
        match b {
            Buf::F32(v) => Some(v.capacity()),
            Buf::U8(_) => None,
        }
    }
    fn unwrap(b: Buf) -> Result<Vec<Self>, Buf> {
        match b {
            Buf::F32(v) => Ok(v),
            other => Err(other),
        }
    }
    fn owned(o: &Owner) -> Option<&ArrayD<Self>> {
        match o {
            Owner::F32(a) => Some(a),
            _ => None,
        }
    }
    fn owner(a: ArrayD<Self>) -> Owner {
        Owner::F32(a)
    }
}

#[derive(Debug)]
struct Pool {
    pid: u32,
    free: Vec<Buf>,
    bytes: usize,
    hits: u64,
    misses: u64,
}

static POOL: Mutex<Pool> =
    Mutex::new(Pool { pid: 0, free: Vec::new(), bytes: 0, hits: 0, misses: 0 });

/// The bound of free bytes (`GELOC_POOL_MB`, read once per process).
fn cap_bytes() -> usize {
    static CAP: OnceLock<usize> = OnceLock::new();
    *CAP.get_or_init(|| {
        let mb = std::env::var("GELOC_POOL_MB")
            .ok()
            .and_then(|s| s.trim().parse::<usize>().ok())
            .unwrap_or(DEFAULT_POOL_MB);
        mb.saturating_mul(1 << 20)
    })
}

/// Run `f` on this process's pool (emptied first when the pid changed: a forked child).
/// The `Python` token documents the locking rule: the pool is only touched with the GIL.
fn with_pool<R>(_py: Python<'_>, f: impl FnOnce(&mut Pool) -> R) -> R {
    let mut guard = match POOL.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    };
    let pid = std::process::id();
    if guard.pid != pid {
        let stale = std::mem::take(&mut guard.free);
        *guard = Pool { pid, free: Vec::new(), bytes: 0, hits: 0, misses: 0 };
        // The parent's buffers: freeing them only unmaps this process's copy-on-write view.
        drop(stale);
    }
    f(&mut guard)
}

/// A buffer of `len` elements: a recycled one (the smallest free one that [`fits`]; stale
/// contents: the caller must overwrite every element) or a freshly zeroed one.
pub fn take<T: Pooled>(py: Python<'_>, len: usize) -> Vec<T> {
    if len.saturating_mul(std::mem::size_of::<T>()) >= MIN_POOLED_BYTES {
        let found = with_pool(py, |p| {
            let best = p
                .free
                .iter()
                .enumerate()
                .filter_map(|(i, b)| T::capacity_of(b).map(|c| (c, i)))
                .filter(|&(c, _)| fits(c, len))
                .min();
            let hit = best.and_then(|(_, i)| {
                let b = p.free.remove(i);
                p.bytes -= b.bytes();
                T::unwrap(b).ok()
            });
            if hit.is_some() {
                p.hits += 1;
            } else {
                p.misses += 1;
            }
            hit
        });
        if let Some(mut v) = found {
            // Within the capacity: no reallocation (a grown tail is zeroed).
            v.resize(len, T::default());
            return v;
        }
    }
    vec![T::default(); len]
}

/// Return a buffer to the pool (or free it: small, larger than the bound, pooling off).
pub fn give(py: Python<'_>, b: Buf) {
    let bytes = b.bytes();
    let cap = cap_bytes();
    if bytes < MIN_POOLED_BYTES || bytes > cap {
        return;
    }
    let evicted = with_pool(py, |p| {
        let mut out = Vec::new();
        while p.bytes + bytes > cap && !p.free.is_empty() {
            let old = p.free.remove(0);
            p.bytes -= old.bytes();
            out.push(old);
        }
        p.bytes += bytes;
        p.free.push(b);
        out
    });
    drop(evicted); // freed after the lock is released
}

/// The base object of a pooled numpy array: owns its buffer and returns it to the pool when
/// Python frees the array.
#[pyclass(frozen, module = "geloc._geloc")]
pub struct Recycled {
    owner: Owner,
}

impl Drop for Recycled {
    fn drop(&mut self) {
        let buf = match std::mem::replace(&mut self.owner, Owner::Gone) {
            Owner::U8(a) => Buf::U8(a.into_raw_vec_and_offset().0),
            Owner::F32(a) => Buf::F32(a.into_raw_vec_and_offset().0),
            Owner::Gone => return,
        };
        // A Python object is deallocated with the GIL held: this only re-enters it.
        Python::with_gil(|py| give(py, buf));
    }
}

/// `v` as a numpy array of `shape` (C order): a pooled array when large, else a plain one.
// The one unsafe call of the crate: numpy's constructor of an array over memory owned by a
// base object (the documented pattern of `PyArray::borrow_from_array`).
#[allow(unsafe_code)]
pub fn array<'py, T: Pooled>(
    py: Python<'py>,
    v: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let bytes = v.len() * std::mem::size_of::<T>();
    let a = ArrayD::from_shape_vec(IxDyn(shape), v)
        .map_err(|e| PyValueError::new_err(format!("array of shape {shape:?}: {e}")))?;
    if bytes < MIN_POOLED_BYTES || cap_bytes() == 0 {
        return Ok(PyArray::from_owned_array(py, a).into_any());
    }
    let owner = Bound::new(py, Recycled { owner: T::owner(a) })?;
    let Some(owned) = T::owned(&owner.get().owner) else {
        return Err(PyValueError::new_err("pooled array: owner of another element type"));
    };
    // SAFETY: the data of `owned` lives in `owner`, which becomes the base object of the
    // returned array; `Recycled` is frozen, so the array is neither moved, reallocated nor
    // touched until `owner` is dropped, which happens only after numpy releases the array.
    let out = unsafe { PyArray::borrow_from_array(owned, owner.clone().into_any()) };
    Ok(out.into_any())
}

/// `buffer_pool_stats()`: the pool of this process as a dict (`free_buffers`, `free_bytes`,
/// `cap_bytes`, `hits`, `misses`).
#[pyfunction]
fn buffer_pool_stats(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let (n, bytes, hits, misses) = with_pool(py, |p| (p.free.len(), p.bytes, p.hits, p.misses));
    let d = PyDict::new(py);
    d.set_item("free_buffers", n)?;
    d.set_item("free_bytes", bytes)?;
    d.set_item("cap_bytes", cap_bytes())?;
    d.set_item("hits", hits)?;
    d.set_item("misses", misses)?;
    Ok(d)
}

/// `clear_buffer_pool()`: free every pooled buffer of this process.
#[pyfunction]
fn clear_buffer_pool(py: Python<'_>) {
    let stale = with_pool(py, |p| {
        p.bytes = 0;
        std::mem::take(&mut p.free)
    });
    drop(stale);
}

/// Register the pool functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Recycled>()?;
    m.add_function(wrap_pyfunction!(buffer_pool_stats, m)?)?;
    m.add_function(wrap_pyfunction!(clear_buffer_pool, m)?)?;
    Ok(())
}
