//! One module per on-disk format. Each exposes byte-level `parse_*` functions returning
//! [`crate::ErrorKind`] and file-level `read_*` functions returning [`crate::FormatError`].

pub(crate) mod bytes;
pub mod colmap;
pub mod npy;
pub mod npy_header;
pub mod npz;
pub mod tfrecord;
pub mod waymo_proto;
pub mod hdf5;
