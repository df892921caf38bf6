//! The error type of the format layer: which file, which format, what is wrong.
//!
//! Byte-level parsers return an [`ErrorKind`]; the file-level entry points wrap it in a
//! [`FormatError`] carrying the path (rerun's "attach the path in one place" pattern).

use std::fmt;
use std::path::{Path, PathBuf};

/// The file formats this crate reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Format {
    /// COLMAP sparse model, text or binary.
    Colmap,
    /// TFRecord framing.
    TfRecord,
    /// Waymo Open Dataset v1 `Frame` protobuf.
    WaymoProto,
    /// NumPy `.npy`.
    Npy,
    /// NumPy `.npz` (zip of `.npy`).
    Npz,
    /// Portable float map (`.pfm`).
    Pfm,
    /// LMB Freiburg `.float3`.
    Float3,
    /// MVSNet / BlendedMVS `*_cam.txt`.
    CamTxt,
    /// ARKitScenes `.pincam`.
    Pincam,
    /// ARKitScenes `.traj`.
    Traj,
    /// RealEstate10K camera `.txt`.
    Re10k,
    /// 16-bit grayscale PNG.
    Png16,
    /// OpenEXR.
    Exr,
    /// HDF5.
    Hdf5,
    /// CO3D gzip-compressed JSON (`.jgz`).
    Jgz,
    /// A JPEG / PNG colour image.
    Image,
    /// A JSON file (Habitat camera params, WildRGB-D metadata).
    Json,
    /// A plain-text list (scene lists, `pair.txt`, pose tables).
    Text,
    /// Stanford PLY mesh.
    Ply,
    /// ScanNet++ iPhone `depth.bin` stream.
    DepthBin,
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Format::Colmap => "COLMAP model",
            Format::TfRecord => "TFRecord",
            Format::WaymoProto => "Waymo Frame proto",
            Format::Npy => "npy",
            Format::Npz => "npz",
            Format::Pfm => "PFM",
            Format::Float3 => "float3",
            Format::CamTxt => "MVSNet cam.txt",
            Format::Pincam => "pincam",
            Format::Traj => "traj",
            Format::Re10k => "RealEstate10K camera file",
            Format::Png16 => "16-bit PNG",
            Format::Exr => "EXR",
            Format::Hdf5 => "HDF5",
            Format::Jgz => "jgz",
            Format::Image => "image",
            Format::Json => "JSON",
            Format::Text => "text",
            Format::Ply => "PLY",
            Format::DepthBin => "ScanNet++ depth.bin",
        };
        f.write_str(s)
    }
}

/// What is wrong with the input, independent of where it came from.
#[derive(Debug, thiserror::Error)]
pub enum ErrorKind {
    /// The operating system refused a read.
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    /// The input ends before a structure it declares.
    #[error("truncated: {what} needs {needed} bytes at offset {offset}, {available} available")]
    Truncated {
        /// The structure being read.
        what: &'static str,
        /// Byte offset where it starts.
        offset: u64,
        /// Bytes it needs.
        needed: u64,
        /// Bytes left.
        available: u64,
    },
    /// The file does not start with the expected magic bytes / header.
    #[error("bad magic: expected {expected}, found {found:?}")]
    BadMagic {
        /// What was expected.
        expected: &'static str,
        /// What was found (lossy, at most a few bytes).
        found: String,
    },
    /// A declared size exceeds a [`crate::Limits`] bound.
    #[error("{what} = {got} exceeds the limit {limit}")]
    TooLarge {
        /// The quantity checked.
        what: &'static str,
        /// Declared value.
        got: u64,
        /// Limit in force.
        limit: u64,
    },
    /// A text format is malformed at a given line.
    #[error("line {line}: {problem}")]
    Line {
        /// 1-based line number.
        line: usize,
        /// What is wrong there.
        problem: String,
    },
    /// A stored checksum does not match the data.
    #[error("record {index} (offset {offset}): {field} CRC32C mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    Crc {
        /// 0-based record index.
        index: u64,
        /// Byte offset of the record.
        offset: u64,
        /// `"length"` or `"data"`.
        field: &'static str,
        /// Masked CRC stored in the file.
        stored: u32,
        /// Masked CRC computed from the bytes.
        computed: u32,
    },
    /// A valid file using a feature this reader does not support.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// Structurally invalid content (wrong counts, inconsistent fields, bad values).
    #[error("{0}")]
    Invalid(String),
    /// An underlying codec (zip, PNG, EXR, HDF5, protobuf, JSON, deflate) rejected the data.
    #[error("{codec} decode error: {message}")]
    Decode {
        /// The codec that failed.
        codec: &'static str,
        /// Its message.
        message: String,
    },
}

impl ErrorKind {
    /// Shorthand for [`ErrorKind::Line`].
    pub fn line(line: usize, problem: impl Into<String>) -> Self {
        ErrorKind::Line { line, problem: problem.into() }
    }

    /// Shorthand for [`ErrorKind::Decode`].
    pub fn decode(codec: &'static str, e: impl fmt::Display) -> Self {
        ErrorKind::Decode { codec, message: e.to_string() }
    }
}

/// An error reading one file: the path, the format and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{}: {format}: {kind}", path.display())]
pub struct FormatError {
    /// The file (or `archive.npz/member.npy`) being read.
    pub path: PathBuf,
    /// Its format.
    pub format: Format,
    /// What is wrong.
    #[source]
    pub kind: ErrorKind,
}

impl FormatError {
    /// Builds an error for `path`.
    pub fn new(path: impl AsRef<Path>, format: Format, kind: ErrorKind) -> Self {
        Self { path: path.as_ref().to_path_buf(), format, kind }
    }
}

/// Attaches a path and format to a byte-level result.
pub trait WithPath<T> {
    /// Wraps the [`ErrorKind`] in a [`FormatError`] for `path`.
    fn with_path(self, path: &Path, format: Format) -> Result<T, FormatError>;
}

impl<T> WithPath<T> for Result<T, ErrorKind> {
    fn with_path(self, path: &Path, format: Format) -> Result<T, FormatError> {
        self.map_err(|kind| FormatError::new(path, format, kind))
    }
}

/// Runs a third-party decoder, turning a panic inside it into [`ErrorKind::Decode`].
///
/// Some decoders assert on malformed input (the `exr` crate's sample reader was seen doing so
/// on mutated files), and this crate's contract is to never panic on hostile bytes. This only
/// helps with `panic = "unwind"` (the workspace default); the decoder's state is dropped.
pub(crate) fn guarded<T>(
    codec: &'static str,
    f: impl FnOnce() -> Result<T, ErrorKind>,
) -> Result<T, ErrorKind> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_owned());
            Err(ErrorKind::Decode { codec, message: format!("decoder panicked: {msg}") })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guarded_turns_panics_into_decode_errors() {
        let r: Result<(), ErrorKind> = guarded("X", || panic!("line should have been filtered"));
        let e = r.unwrap_err();
        assert!(matches!(e, ErrorKind::Decode { codec: "X", .. }));
        assert!(e.to_string().contains("line should have been filtered"), "{e}");
        assert_eq!(guarded("X", || Ok(5)).unwrap(), 5);
        let e = FormatError::new("/d/f.exr", Format::Exr, e);
        assert!(e.to_string().starts_with("/d/f.exr: EXR: X decode error"), "{e}");
    }
}
