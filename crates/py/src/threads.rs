//! The rayon pool of this process: batched reads and solves run in it (`install`), never in
//! rayon's global pool. A process started by `fork` inherits the parent's pool object but
//! none of its threads: work injected there would wait forever. So the pool is keyed by pid
//! and rebuilt on first use in a new process (the inherited one is leaked, never touched).
//! Built lazily: importing geloc starts no threads. Size: `RAYON_NUM_THREADS` if set, else
//! rayon's default (the number of CPUs). The lock is only taken with the GIL held (before
//! the GIL is released for the work), so no other thread holds it when the process forks.

use std::sync::{Arc, Mutex};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

static POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// The pool of this process (built on first use, rebuilt after fork).
pub fn pool(_py: Python<'_>) -> PyResult<Arc<rayon::ThreadPool>> {
    let mut guard = match POOL.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    };
    let pid = std::process::id();
    if let Some((p, pool)) = guard.as_ref() {
        if *p == pid {
            return Ok(Arc::clone(pool));
        }
    }
    if let Some(inherited) = guard.take() {
        // The parent's pool: its threads do not exist here; dropping it would signal them.
        std::mem::forget(inherited);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("geloc-{i}"))
        .build()
        .map_err(|e| PyRuntimeError::new_err(format!("geloc: cannot start threads: {e}")))?;
    let pool = Arc::new(pool);
    *guard = Some((pid, Arc::clone(&pool)));
    Ok(pool)
}
