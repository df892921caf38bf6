//! One module per on-disk format. Each exposes byte-level `parse_*` functions returning
//! [`crate::ErrorKind`] and file-level `read_*` functions returning [`crate::FormatError`].

pub(crate) mod bytes;
pub mod cam_txt;
pub mod colmap;
pub mod depth_bin;
pub mod exr;
pub mod float3;
pub mod hdf5;
pub mod image_size;
pub mod jgz;
pub mod lz4_block;
pub mod npy;
pub mod npy_header;
pub mod npz;
pub mod pfm;
pub mod pincam;
pub mod ply;
pub mod png16;
pub mod re10k;
pub(crate) mod text;
pub mod tfrecord;
pub mod traj;
pub mod waymo_camera;
pub mod waymo_lidar;
pub mod waymo_proto;
