//! HDF5 datasets via the pure-Rust `hdf5-reader` crate (no system libhdf5): MegaDepth
//! `dense*/depths/*.h5` hold a 2D float32 dataset `depth` (chunked 64x64 with gzip in the real
//! release; contiguous files are read too). 0 = invalid depth, values as stored.
//!
//! Bounds: the file size is checked against [`Limits::max_file_bytes`], the dataset shape
//! against [`Limits::max_dim`] / [`Limits::max_array_bytes`] before the output buffer is
//! allocated, and the reader's own chunk / read budgets are set from the same limits.

use std::path::Path;

use hdf5_reader::{Hdf5File, OpenOptions};

use crate::error::{guarded, ErrorKind, Format, FormatError, WithPath};
use crate::limits::Limits;

/// A 2D float32 array read from HDF5, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct H5Array2 {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `height * width` values, row-major.
    pub data: Vec<f32>,
}

fn open(path: &Path, limits: &Limits) -> Result<Hdf5File, FormatError> {
    let err = |k| FormatError::new(path, Format::Hdf5, k);
    let len = std::fs::metadata(path).map_err(|e| err(ErrorKind::Io(e)))?.len();
    Limits::check("file size", len, limits.max_file_bytes).map_err(err)?;
    let budget = usize::try_from(limits.max_array_bytes).unwrap_or(usize::MAX);
    let opts = OpenOptions::default()
        .with_max_read_bytes(budget)
        .with_max_chunk_bytes(budget.min(256 << 20))
        .with_chunk_cache_bytes(16 << 20);
    Hdf5File::open_with_options(path, opts).map_err(|e| err(ErrorKind::decode("HDF5", e)))
}

/// Reads the 2D float dataset `name` (f32 or f64 storage, returned as f32). A panic inside
/// the HDF5 crate is reported as a decode error.
pub fn read_f32_2d(path: &Path, name: &str, limits: &Limits) -> Result<H5Array2, FormatError> {
    // Inner errors all carry this path and format, so unwrapping the kind is lossless.
    guarded("HDF5", || read_unguarded(path, name, limits).map_err(|e| e.kind))
        .with_path(path, Format::Hdf5)
}

fn read_unguarded(path: &Path, name: &str, limits: &Limits) -> Result<H5Array2, FormatError> {
    let err = |k| FormatError::new(path, Format::Hdf5, k);
    let file = open(path, limits)?;
    let ds = file.dataset(name).map_err(|e| err(ErrorKind::decode("HDF5", e)))?;
    let shape = ds.shape().to_vec();
    let [h, w] = shape[..] else {
        return Err(err(ErrorKind::Invalid(format!(
            "dataset {name:?} has shape {shape:?}, expected 2D"
        ))));
    };
    limits.array_bytes(&[h, w], 4).map_err(err)?;
    let (h, w) = (h as usize, w as usize);
    let mut data = vec![0f32; h * w];
    ds.read_into(&mut data).map_err(|e| err(ErrorKind::decode("HDF5", e)))?;
    Ok(H5Array2 { height: h, width: w, data })
}

/// Reads a MegaDepth depth file (dataset `depth`).
pub fn read_megadepth_depth(path: &Path, limits: &Limits) -> Result<H5Array2, FormatError> {
    read_f32_2d(path, "depth", limits)
}

/// Names of the datasets in the root group, sorted.
pub fn root_datasets(path: &Path, limits: &Limits) -> Result<Vec<String>, FormatError> {
    let err = |e| FormatError::new(path, Format::Hdf5, ErrorKind::decode("HDF5", e));
    let file = open(path, limits)?;
    let root = file.root_group().map_err(err)?;
    let mut names: Vec<String> =
        root.datasets().map_err(err)?.iter().map(|d| d.name().to_owned()).collect();
    names.sort();
    Ok(names)
}
