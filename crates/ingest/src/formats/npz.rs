//! NumPy `.npz` archives: a zip (stored or deflate) of `<key>.npy` members, as written by
//! `np.savez` / `np.savez_compressed`.
//!
//! Member sizes declared in the zip directory are checked against [`Limits`], and each
//! member is inflated through a bounded reader (declared sizes can lie). A file that is not
//! a zip — e.g. LoFTR's MegaDepth "npz" files, which are pickles — is reported as
//! [`ErrorKind::BadMagic`].

use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use crate::error::{ErrorKind, Format, FormatError};
use crate::formats::npy::{parse_npy, NpyArray};
use crate::limits::Limits;

/// An open `.npz` archive.
pub struct Npz<R> {
    archive: zip::ZipArchive<R>,
    keys: Vec<String>,
    path: PathBuf,
    limits: Limits,
}

impl<R> std::fmt::Debug for Npz<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Npz").field("path", &self.path).field("keys", &self.keys).finish()
    }
}

impl Npz<BufReader<File>> {
    /// Opens an `.npz` file.
    pub fn open(path: &Path, limits: &Limits) -> Result<Self, FormatError> {
        let f =
            File::open(path).map_err(|e| FormatError::new(path, Format::Npz, ErrorKind::Io(e)))?;
        let mut r = BufReader::new(f);
        let mut magic = [0u8; 4];
        let n = r
            .read(&mut magic)
            .map_err(|e| FormatError::new(path, Format::Npz, ErrorKind::Io(e)))?;
        if n < 4 || &magic != b"PK\x03\x04" && &magic != b"PK\x05\x06" {
            let found = String::from_utf8_lossy(&magic[..n]).into_owned();
            return Err(FormatError::new(
                path,
                Format::Npz,
                ErrorKind::BadMagic { expected: "zip (PK\\x03\\x04)", found },
            ));
        }
        r.rewind().map_err(|e| FormatError::new(path, Format::Npz, ErrorKind::Io(e)))?;
        Self::new(r, path, limits)
    }
}

impl<R: Read + Seek> Npz<R> {
    /// Wraps any seekable reader; `path` names the source in errors.
    pub fn new(reader: R, path: &Path, limits: &Limits) -> Result<Self, FormatError> {
        let archive = zip::ZipArchive::new(reader)
            .map_err(|e| FormatError::new(path, Format::Npz, ErrorKind::decode("zip", e)))?;
        limits
            .check_items("npz members", archive.len() as u64)
            .map_err(|k| FormatError::new(path, Format::Npz, k))?;
        let mut keys = Vec::with_capacity(archive.len());
        for name in archive.file_names() {
            let name =
                name.map_err(|e| FormatError::new(path, Format::Npz, ErrorKind::decode("zip", e)))?;
            keys.push(name.strip_suffix(".npy").unwrap_or(&name).to_owned());
        }
        keys.sort();
        Ok(Self { archive, keys, path: path.to_path_buf(), limits: *limits })
    }

    /// Array keys (member names without `.npy`), sorted.
    pub fn keys(&self) -> &[String] {
        &self.keys
    }

    /// Reads the array stored under `key` (member `key.npy`).
    pub fn array(&mut self, key: &str) -> Result<NpyArray, FormatError> {
        let member = format!("{key}.npy");
        let mpath = self.path.join(&member);
        let err = |k| FormatError::new(&mpath, Format::Npz, k);
        let bytes = {
            let file = match self.archive.by_name(&member) {
                Ok(f) => f,
                Err(zip::result::ZipError::FileNotFound) => {
                    return Err(err(ErrorKind::Invalid(format!(
                        "no array {key:?} (keys: {:?})",
                        self.keys
                    ))))
                }
                Err(e) => return Err(err(ErrorKind::decode("zip", e))),
            };
            let max = self.limits.max_array_bytes.saturating_add(1 << 20);
            Limits::check("npz member size", file.size(), max).map_err(err)?;
            let mut bytes = Vec::new();
            file.take(max + 1)
                .read_to_end(&mut bytes)
                .map_err(|e| err(ErrorKind::decode("zip", e)))?;
            Limits::check("npz member size", bytes.len() as u64, max).map_err(err)?;
            bytes
        };
        parse_npy(&bytes, &self.limits).map_err(|k| FormatError::new(&mpath, Format::Npy, k))
    }
}

/// Reads every array of an `.npz` file, sorted by key.
pub fn read_npz(path: &Path, limits: &Limits) -> Result<Vec<(String, NpyArray)>, FormatError> {
    let mut z = Npz::open(path, limits)?;
    let keys = z.keys().to_vec();
    keys.into_iter().map(|k| z.array(&k).map(|a| (k, a))).collect()
}
