//! `geloc-py`: the native part of the Python package `geloc` (module `geloc._geloc`).
//!
//! * [`arrays`]: numpy input validation (float32 / float64, shapes) into f64 buffers.
//! * [`geometry`]: `correspondences_3d2d` and `weighted_ransac_pnp`, single and batched.
//! * [`plan`]: `Plan` (mixture + pair tables) and per-epoch rank batches.
//! * [`data`]: `Reader` (a training-shard set) delivering pairs as numpy arrays, and
//!   `write_synthetic_set` (real shards and a pair table from `geloc-synth` scenes).
//! * [`views`]: `Reader.read_view_batch`, a batch in the dtypes of the DUSt3R view dicts
//!   (what `PairDataset.__getitems__` slices), and the in-process Rust reference loop of the
//!   benchmark.
//! * [`threads`]: the per-process rayon pool (rebuilt after fork) every parallel call uses.
//! * [`pool`]: recycled output buffers (large arrays return their memory for reuse once
//!   Python frees them).
//!
//! Every solve and read runs with the GIL released. Errors raise the `geloc.GelocError`
//! hierarchy defined here.

use pyo3::prelude::*;

pub mod arrays;
pub mod data;
pub mod geometry;
pub mod plan;
pub mod pool;
pub mod threads;
pub mod views;

/// A `geloc` exception (classes defined in `geloc/_errors.py`: `GelocError` and its
/// subclasses `CorruptRecordError`, `ShardError`, `PlanError`, `SolverError`) carrying `msg`.
pub fn geloc_err(py: Python<'_>, class: &str, msg: String) -> PyErr {
    let made = py
        .import("geloc._errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1((msg.clone(),)));
    match made {
        Ok(v) => PyErr::from_value(v),
        Err(e) => e,
    }
}

/// The native module.
#[pymodule]
fn _geloc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    geometry::register(m)?;
    plan::register(m)?;
    data::register(m)?;
    pool::register(m)?;
    views::register(m)?;
    Ok(())
}
