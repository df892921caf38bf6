//! Plumbing shared by every built-in adapter: sorted directory listings (which never list the
//! layout writers' `_geloc_ground_truth/` folder), the scene-listing checks
//! ([`require_dir`], [`found_scenes`]), per-frame faults and the loop that turns per-frame
//! results into sink items ([`Fault`], [`send_frames`]), colour-image loading, 8-bit mask and
//! 16-bit depth PNG decoding with size checks, f32 depth checks, and fixed-size numeric arrays
//! from npz files. No camera-convention arithmetic lives here: each adapter converts its own
//! dataset's conventions.

use std::path::{Path, PathBuf};

use geloc_core::DepthMap;

use crate::adapter::{AdapterError, RawView, RgbImage, SceneItem, SceneRef, Sink, Skip};
use crate::error::{ErrorKind, Format, FormatError, WithPath};
use crate::formats::image_size::{image_dimensions, ImageEncoding};
use crate::formats::npz::Npz;
use crate::formats::png16::read_png16;
use crate::limits::{read_file, Limits};

/// Folder written by the layout writers next to a native layout (never a scene).
pub(crate) const GROUND_TRUTH_DIR: &str = "_geloc_ground_truth";

/// Entries of `dir`, sorted by path, without the ground-truth folder.
pub(crate) fn entries(dir: &Path) -> Result<Vec<PathBuf>, AdapterError> {
    let io = |source| AdapterError::Io { path: dir.to_path_buf(), source };
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.file_name().is_some_and(|n| n != GROUND_TRUTH_DIR) {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

/// Sub-directories of `dir` with their UTF-8 names, sorted.
pub(crate) fn subdirs(dir: &Path) -> Result<Vec<(String, PathBuf)>, AdapterError> {
    Ok(entries(dir)?
        .into_iter()
        .filter(|p| p.is_dir())
        .filter_map(|p| p.file_name().and_then(|n| n.to_str()).map(|n| (n.to_owned(), p.clone())))
        .collect())
}

/// The names of the files in `dir` ending with `suffix`, with the suffix removed, sorted.
pub(crate) fn stems_with_suffix(dir: &Path, suffix: &str) -> Result<Vec<String>, AdapterError> {
    let mut v: Vec<String> = entries(dir)?
        .iter()
        .filter_map(|p| p.file_name()?.to_str()?.strip_suffix(suffix).map(str::to_owned))
        .collect();
    v.sort();
    Ok(v)
}

/// Whether `dir` directly holds a file with extension `ext` (e.g. `"npz"`).
pub(crate) fn has_extension(dir: &Path, ext: &str) -> bool {
    std::fs::read_dir(dir).is_ok_and(|mut it| {
        it.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == ext)))
    })
}

/// The "not this layout" error of `dataset` for `root`.
pub(crate) fn incompatible(
    dataset: &'static str,
    root: &Path,
    reason: impl Into<String>,
) -> AdapterError {
    AdapterError::Incompatible { dataset, root: root.to_path_buf(), reason: reason.into() }
}

/// `Incompatible` ("not a directory") unless `root` is a directory.
pub(crate) fn require_dir(dataset: &'static str, root: &Path) -> Result<(), AdapterError> {
    if root.is_dir() {
        Ok(())
    } else {
        Err(incompatible(dataset, root, "not a directory"))
    }
}

/// The scene reference `name` of `dataset` under `root`.
pub(crate) fn scene_ref(dataset: &'static str, root: &Path, name: String) -> SceneRef {
    SceneRef { dataset, name, root: root.to_path_buf() }
}

/// The scenes found under `root`, sorted; `Incompatible` with `reason` when there are none.
pub(crate) fn found_scenes(
    dataset: &'static str,
    root: &Path,
    mut scenes: Vec<SceneRef>,
    reason: impl Into<String>,
) -> Result<Vec<SceneRef>, AdapterError> {
    if scenes.is_empty() {
        return Err(incompatible(dataset, root, reason));
    }
    scenes.sort();
    Ok(scenes)
}

/// A frame that could not be turned into a view: the file at fault, a reason code, detail.
#[derive(Debug)]
pub(crate) struct Fault {
    /// File at fault (or that was expected).
    pub path: PathBuf,
    /// Machine-readable reason code.
    pub reason: &'static str,
    /// Human-readable detail.
    pub detail: String,
}

impl Fault {
    /// A fault for `path`.
    pub(crate) fn new(path: &Path, reason: &'static str, detail: impl ToString) -> Self {
        Self { path: path.to_path_buf(), reason, detail: detail.to_string() }
    }

    /// The skip item of this fault for `frame` of `scene`.
    pub(crate) fn item(self, scene: &str, frame: &str) -> SceneItem {
        SceneItem::Skipped(Skip {
            scene: scene.to_owned(),
            frame_id: Some(frame.to_owned()),
            path: self.path,
            reason: self.reason,
            detail: self.detail,
        })
    }
}

/// The sink item of one frame's result.
pub(crate) fn frame_item(scene: &str, frame: &str, r: Result<RawView, Fault>) -> SceneItem {
    match r {
        Ok(v) => SceneItem::View(Box::new(v)),
        Err(f) => f.item(scene, frame),
    }
}

/// Sends the frames `(frame id, data)` of `scene`, in frame-id (byte) order, to `sink` as
/// views or skips (`view` builds a frame's view, on the rayon pool: [`Sink::send_parallel`]);
/// stops early when the sink asks to.
pub(crate) fn send_frames<T: Send>(
    scene: &str,
    frames: impl IntoIterator<Item = (String, T)>,
    sink: &mut Sink<'_>,
    view: impl Fn(&str, T) -> Result<RawView, Fault> + Sync,
) {
    let mut frames: Vec<(String, T)> = frames.into_iter().collect();
    // Store order: frame ids in byte order (stable: of equal ids, the first is kept).
    frames.sort_by(|a, b| a.0.cmp(&b.0));
    let _ = sink.send_parallel(frames, |(id, data)| {
        let r = guarded(|| view(&id, data));
        vec![frame_item(scene, &id, r)]
    });
}

/// Runs one frame's `view`; a panic becomes this frame's `frame_adapter_panic` fault (an
/// adapter bug, reported and counted, and independent of how frames were batched).
pub(crate) fn guarded(view: impl FnOnce() -> Result<RawView, Fault>) -> Result<RawView, Fault> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(view)).unwrap_or_else(|_| {
        Err(Fault::new(Path::new(""), "frame_adapter_panic", "reading this frame panicked"))
    })
}

/// Buffers of type `T` shared by the parallel frames of a scene: [`ScratchPool::with`] lends
/// one (a fresh `T::default()` when none is free) and takes it back afterwards. The pool's
/// lock is never held while the buffer is in use. Nothing may depend on a buffer's earlier
/// contents: which buffer a frame gets depends on timing.
#[derive(Debug, Default)]
pub(crate) struct ScratchPool<T> {
    free: std::sync::Mutex<Vec<T>>,
}

impl<T: Default> ScratchPool<T> {
    /// Runs `f` with a buffer of the pool.
    pub fn with<R>(&self, f: impl FnOnce(&mut T) -> R) -> R {
        let lock = || self.free.lock().unwrap_or_else(|p| p.into_inner());
        let mut t = lock().pop().unwrap_or_default();
        let r = f(&mut t);
        lock().push(t);
        r
    }
}

/// Reads an encoded JPEG / PNG and its size from its header. Missing file: `missing_image`;
/// unreadable or undecodable header, or a zero-sized image: `bad_image`.
pub(crate) fn load_rgb(path: &Path, limits: &Limits) -> Result<(RgbImage, u32, u32), Fault> {
    if !path.is_file() {
        return Err(Fault::new(path, "missing_image", "image file not found"));
    }
    let bytes =
        read_file(path, Format::Image, limits).map_err(|e| Fault::new(path, "bad_image", e))?;
    let (encoding, w, h) = image_dimensions(&bytes)
        .map_err(|e| Fault::new(path, "bad_image", FormatError::new(path, Format::Image, e)))?;
    if w == 0 || h == 0 {
        return Err(Fault::new(
            path,
            "bad_image",
            format!("{}: empty image {w}x{h}", path.display()),
        ));
    }
    Ok((RgbImage { bytes, encoding }, w, h))
}

/// [`load_rgb`], and the file must be complete: a JPEG ending with the EOI marker (up to 64
/// bytes of trailing padding, which occurs in the wild, are accepted), a PNG ending with its
/// IEND chunk; a truncated file is `bad_image`.
pub(crate) fn load_rgb_complete(
    path: &Path,
    limits: &Limits,
) -> Result<(RgbImage, u32, u32), Fault> {
    let (img, w, h) = load_rgb(path, limits)?;
    let complete = match img.encoding {
        ImageEncoding::Jpeg => img.bytes.windows(2).rev().take(64).any(|w| w == [0xff, 0xd9]),
        ImageEncoding::Png => {
            img.bytes.ends_with(&[0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82])
        }
    };
    if !complete {
        return Err(Fault::new(
            path,
            "bad_image",
            format!("{}: image: truncated ({:?} end marker missing)", path.display(), img.encoding),
        ));
    }
    Ok((img, w, h))
}

/// Builds a depth map of `w x h` from f32 values that must match the image size; NaN,
/// infinite and negative values are zeroed (counted in the returned total).
pub(crate) fn depth_f32(
    path: &Path,
    dims: (usize, usize),
    size: (u32, u32),
    data: Vec<f32>,
) -> Result<(DepthMap, usize), Fault> {
    depth_f32_at_most(path, dims, size, data, f32::INFINITY)
}

/// [`depth_f32`] that also zeroes the values above `max`, in the same pass
/// ([`DepthMap::from_f32_at_most`]; not counted as sanitised).
pub(crate) fn depth_f32_at_most(
    path: &Path,
    (dw, dh): (usize, usize),
    (w, h): (u32, u32),
    data: Vec<f32>,
    max: f32,
) -> Result<(DepthMap, usize), Fault> {
    if (dw, dh) != (w as usize, h as usize) {
        return Err(Fault::new(
            path,
            "depth_size_mismatch",
            format!("{}: depth is {dw}x{dh}, image is {w}x{h}", path.display()),
        ));
    }
    let (d, s) = DepthMap::from_f32_at_most(dw, dh, data, max)
        .map_err(|e| Fault::new(path, "bad_depth", format!("{}: {e}", path.display())))?;
    Ok((d, s.non_finite + s.negative))
}

/// Reads a 16-bit grey depth PNG of the image size `w x h` as `sample * scale` (0 = invalid).
/// Undecodable: `bad_depth`; another size: `depth_size_mismatch`.
pub(crate) fn depth_png16(
    path: &Path,
    (w, h): (u32, u32),
    scale: f64,
    limits: &Limits,
) -> Result<DepthMap, Fault> {
    let g = read_png16(path, limits).map_err(|e| Fault::new(path, "bad_depth", e))?;
    if (g.width, g.height) != (w, h) {
        return Err(Fault::new(
            path,
            "depth_size_mismatch",
            format!("{}: depth is {}x{}, image is {w}x{h}", path.display(), g.width, g.height),
        ));
    }
    DepthMap::from_u16(w as usize, h as usize, &g.data, scale)
        .map_err(|e| Fault::new(path, "bad_depth", format!("{}: {e}", path.display())))
}

/// An 8-bit single-channel image (mask), row-major.
#[derive(Debug)]
pub(crate) struct Gray8 {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Samples.
    pub data: Vec<u8>,
}

/// Decodes an 8-bit grayscale PNG (masks); other colour types are refused.
pub(crate) fn read_mask_png(path: &Path, limits: &Limits) -> Result<Gray8, FormatError> {
    let bytes = read_file(path, Format::Image, limits)?;
    decode_mask_png(&bytes, limits).with_path(path, Format::Image)
}

/// Decodes an 8-bit greyscale PNG mask (other PNG kinds are refused, as they are not masks).
/// Through the image crate's PNG decoder, the one the codec-only bound of
/// `scripts/bench_ingest.sh` measures too (it writes into one buffer of the final size).
fn decode_mask_png(bytes: &[u8], limits: &Limits) -> Result<Gray8, ErrorKind> {
    use image::ImageDecoder;
    // IHDR, the first chunk: width, height, bit depth (byte 24), colour type (byte 25).
    let header =
        bytes.get(..26).filter(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && &b[12..16] == b"IHDR");
    let header = header.ok_or_else(|| ErrorKind::Invalid("not a PNG file (no IHDR)".into()))?;
    if (header[24], header[25]) != (8, 0) {
        return Err(ErrorKind::Unsupported(format!(
            "mask PNG has bit depth {} and colour type {}, expected 8-bit grayscale (8, 0)",
            header[24], header[25]
        )));
    }
    let mut lim = image::Limits::default();
    lim.max_alloc = Some(limits.max_array_bytes);
    let dec = image::codecs::png::PngDecoder::with_limits(std::io::Cursor::new(bytes), lim)
        .map_err(|e| ErrorKind::decode("PNG", e))?;
    let (w, h) = dec.dimensions();
    if dec.color_type() != image::ColorType::L8 {
        return Err(ErrorKind::Unsupported(format!(
            "mask PNG decodes to {:?}, expected 8-bit grayscale",
            dec.color_type()
        )));
    }
    let n = limits.array_bytes(&[u64::from(w), u64::from(h)], 1)? as usize;
    if dec.total_bytes() != n as u64 {
        return Err(ErrorKind::Invalid(format!(
            "mask PNG of {w}x{h} holds {} bytes",
            dec.total_bytes()
        )));
    }
    let mut data = vec![0u8; n];
    dec.read_image(&mut data).map_err(|e| ErrorKind::decode("PNG", e))?;
    Ok(Gray8 { width: w, height: h, data })
}

/// Reads a mask PNG of the image size `w x h` and zeroes `depth` where `keep(sample)` is
/// false. Reasons: `missing_mask` / `bad_mask` (undecodable), `size_reason` (other size).
pub(crate) fn apply_mask(
    depth: &mut DepthMap,
    path: &Path,
    (w, h): (u32, u32),
    size_reason: &'static str,
    keep: impl Fn(u8) -> bool,
    limits: &Limits,
) -> Result<(), Fault> {
    let mask = read_mask_of_size(path, (w, h), size_reason, limits)?;
    zero_unkept(depth.data_mut(), &mask.data, keep);
    Ok(())
}

/// Reads the mask PNG `path` of an image of `w x h`. Reasons: `missing_mask` / `bad_mask`
/// (undecodable), `size_reason` (other size).
pub(crate) fn read_mask_of_size(
    path: &Path,
    (w, h): (u32, u32),
    size_reason: &'static str,
    limits: &Limits,
) -> Result<Gray8, Fault> {
    let mask = read_mask_png(path, limits).map_err(|e| {
        let reason = if path.is_file() { "bad_mask" } else { "missing_mask" };
        Fault::new(path, reason, e)
    })?;
    if (mask.width, mask.height) != (w, h) {
        return Err(Fault::new(
            path,
            size_reason,
            format!("{}: mask is {}x{}, image is {w}x{h}", path.display(), mask.width, mask.height),
        ));
    }
    Ok(mask)
}

/// Sets `depth[i]` to 0 where `keep(mask[i])` is false. `keep` is evaluated once per sample
/// value; when it keeps exactly the samples >= some threshold (every mask rule of the
/// built-in adapters: `m != 0`, `m == 255`, `m / 255 > 0.1`), the pass is a vectorised
/// comparison, else a branch-free table lookup.
fn zero_unkept(depth: &mut [f32], mask: &[u8], keep: impl Fn(u8) -> bool) {
    let table: [bool; 256] = std::array::from_fn(|i| keep(i as u8));
    let threshold = table.iter().position(|&k| k).unwrap_or(256);
    let bits = |z: f32, k: bool| f32::from_bits(z.to_bits() & 0u32.wrapping_sub(u32::from(k)));
    // AVX2 where the CPU has it (`simd::dispatch`, the same result).
    geloc_core::simd::dispatch(
        #[inline(always)]
        || zero_unkept_pass(depth, mask, &table, threshold, bits),
    );
}

/// The pass of [`zero_unkept`].
#[inline(always)]
fn zero_unkept_pass(
    depth: &mut [f32],
    mask: &[u8],
    table: &[bool; 256],
    threshold: usize,
    bits: impl Fn(f32, bool) -> f32,
) {
    if threshold == 256 {
        // Nothing is kept.
        for (z, _) in depth.iter_mut().zip(mask) {
            *z = 0.0;
        }
    } else if table[threshold..].iter().all(|&k| k) {
        let t = threshold as u8;
        // Reading a copy of each block keeps the stores plain (`simd::update_blocks`).
        geloc_core::simd::update_blocks(
            depth,
            #[inline(always)]
            |off, block, old| {
                let m = mask.get(off..).unwrap_or(&[]);
                for ((z, &x), &m) in block.iter_mut().zip(old).zip(m) {
                    *z = bits(x, m >= t);
                }
            },
        );
    } else {
        for (z, &m) in depth.iter_mut().zip(mask) {
            *z = bits(*z, table[usize::from(m)]);
        }
    }
}

/// A file-backed npz archive.
pub(crate) type NpzFile = Npz<std::io::BufReader<std::fs::File>>;

/// Opens an npz archive; failures are `bad_camera` faults naming it.
pub(crate) fn open_npz(path: &Path, limits: &Limits) -> Result<NpzFile, Fault> {
    Npz::open(path, limits).map_err(|e| Fault::new(path, "bad_camera", e))
}

/// The numeric array `key` of an npz archive as exactly `N` f64 values (e.g. a 3x3 matrix,
/// row-major); a missing key, a non-numeric dtype or another element count is a `bad_camera`
/// fault naming the file and key.
pub(crate) fn npz_f64s<const N: usize>(
    z: &mut NpzFile,
    key: &str,
    path: &Path,
) -> Result<[f64; N], Fault> {
    let a = z.array(key).map_err(|e| Fault::new(path, "bad_camera", e))?;
    let v = a
        .to_f64()
        .map_err(|e| Fault::new(path, "bad_camera", format!("{}: {key}: {e}", path.display())))?;
    let n = v.len();
    <[f64; N]>::try_from(v).map_err(|_| {
        Fault::new(
            path,
            "bad_camera",
            format!("{}: {key} has {n} values, expected {N}", path.display()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_unkept_matches_the_rule_for_threshold_and_other_rules() {
        let n = 1000;
        let mask: Vec<u8> = (0..n).map(|i| (i * 37 % 256) as u8).collect();
        let depth: Vec<f32> =
            (0..n).map(|i| if i % 7 == 0 { -0.0 } else { i as f32 * 0.25 }).collect();
        let rules: [&dyn Fn(u8) -> bool; 6] = [
            &|m| m != 0,
            &|m| m == 255,
            &|m| f64::from(m) / 255.0 > 0.1,
            &|m| m % 3 == 0,
            &|_| false,
            &|_| true,
        ];
        for (r, keep) in rules.iter().enumerate() {
            let mut got = depth.clone();
            zero_unkept(&mut got, &mask, keep);
            for i in 0..n {
                let want = if keep(mask[i]) { depth[i] } else { 0.0 };
                assert_eq!(got[i].to_bits(), want.to_bits(), "rule {r}, pixel {i}");
            }
        }
    }

    #[test]
    fn mask_png_decodes_to_its_samples() {
        let (w, h) = (5u32, 3u32);
        let data: Vec<u8> = (0..w * h).map(|i| (i * 17) as u8).collect();
        let mut b = Vec::new();
        let mut enc = png::Encoder::new(&mut b, w, h);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&data).unwrap();
        let g = decode_mask_png(&b, &Limits::default()).unwrap();
        assert_eq!((g.width, g.height, g.data), (w, h, data.clone()));
        assert!(decode_mask_png(&b[..b.len() / 2], &Limits::default()).is_err());
        assert!(decode_mask_png(&b[..20], &Limits::default()).is_err());
        // Not 8-bit grey: refused, naming what it is.
        for (color, depth, ch) in [
            (png::ColorType::Grayscale, png::BitDepth::Sixteen, 2),
            (png::ColorType::Rgb, png::BitDepth::Eight, 3),
            (png::ColorType::Grayscale, png::BitDepth::Four, 0),
        ] {
            let mut b = Vec::new();
            let mut enc = png::Encoder::new(&mut b, w, h);
            enc.set_color(color);
            enc.set_depth(depth);
            let bytes = if ch == 0 {
                vec![0u8; (h * w.div_ceil(2)) as usize]
            } else {
                vec![0u8; (w * h) as usize * ch]
            };
            enc.write_header().unwrap().write_image_data(&bytes).unwrap();
            let e = decode_mask_png(&b, &Limits::default()).unwrap_err().to_string();
            assert!(e.contains("expected 8-bit grayscale"), "{e}");
        }
        // A mask larger than the allocation limit is refused before decoding.
        let small = Limits { max_array_bytes: 8, ..Limits::default() };
        assert!(decode_mask_png(&b, &small).is_err());
    }
}
