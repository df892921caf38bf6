//! `geloc-ingest`: reading the raw releases of the ten training datasets.
//!
//! [`adapter`] defines the dataset adapter contract ([`adapter::Adapter`], [`adapter::RawView`],
//! [`adapter::Registry`]); [`adapters`] holds the built-in adapters; [`alloc`] the allocator
//! settings an ingest program applies to itself.
//!
//! The *file format layer* ([`formats`]) has one module per on-disk
//! format (COLMAP models, TFRecord + Waymo `Frame` protos, NumPy `.npy`/`.npz`, PFM, LMB
//! `.float3`, MVSNet `cam.txt`, ARKitScenes `.pincam`/`.traj`, RealEstate10K camera files,
//! 16-bit PNG, single-channel EXR, HDF5 depth, CO3D `.jgz` annotations).
//!
//! Every parser is bounded by a [`Limits`] value (no allocation is sized from an untrusted
//! length before it is checked), never panics on hostile bytes, and reports a
//! [`FormatError`] naming the file, the format and what is wrong. Parsers return values
//! *as stored in the file*: camera-convention conversions live in `geloc-core` and in the
//! dataset adapters built on top of this layer.

pub mod adapter;
pub mod adapters;
pub mod alloc;
pub mod error;
pub mod formats;
pub mod ingest_log;
pub mod limits;
pub mod manifest;
pub mod raster;
pub mod run;
pub mod store;
pub mod undistort;

pub use adapter::{Adapter, AdapterError, RawView, Registry};
pub use error::{ErrorKind, Format, FormatError};
pub use limits::Limits;
