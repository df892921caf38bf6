//! `Reader.read_view_batch`: a batch of pairs in the dtypes of the DUSt3R / ReLoc3R view
//! dicts, filled by the Rust batch reader with the GIL released. The float32 normalised
//! images `(3, H, W)` (converted by the batch reader right after each decode, bit-identical
//! to DUSt3R's `ImgNorm`, `x / 127.5 - 1` in float32: `geloc_train::imgnorm::to_chw`),
//! float32 K / poses and bool masks are produced in Rust, so Python only slices
//! views out of the batch arrays (`geloc.PairDataset.__getitems__`). With
//! [`ImgFormat::Uint8`] the decoded `(H, W, 3)` bytes are returned instead, unconverted (for
//! trainers that normalise on the GPU: a quarter of the bytes and no conversion pass).
//!
//! Buffers: with float images the byte images the batch reader decodes into are internal
//! (taken from and returned to the buffer pool, [`crate::pool`]); every returned array is
//! fresh, large ones pooled: geloc never writes an array again once it has been returned.

use geloc_corr3d2d::DepthTestConfig;
use geloc_train::{PairBatch, TrainError};
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::data::{train_err, Reader};
use crate::pool;

/// The image dtype of `read_view_batch` (`img="float32"` or `img="uint8"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImgFormat {
    /// DUSt3R's normalised `(3, H, W)` float32.
    Float32,
    /// The decoded `(H, W, 3)` bytes.
    Uint8,
}

impl ImgFormat {
    /// Parse the Python argument.
    pub fn parse(s: &str) -> PyResult<Self> {
        match s {
            "float32" => Ok(Self::Float32),
            "uint8" => Ok(Self::Uint8),
            _ => Err(PyValueError::new_err(format!(
                "img={s:?}: expected \"float32\" (normalised (3, H, W)) or \"uint8\" ((H, W, 3))"
            ))),
        }
    }
}

/// Per-view metadata the batch reader does not return.
struct Meta {
    key: String,
    metric: bool,
    has_depth: bool,
}

/// Everything computed with the GIL released.
struct Filled {
    b: PairBatch,
    meta: Vec<[Meta; 2]>,
}

fn k33(k: &[f64]) -> [f32; 9] {
    let (fx, fy, cx, cy) = (k[0] as f32, k[1] as f32, k[2] as f32, k[3] as f32);
    [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

fn bools(v: &[u8]) -> Vec<bool> {
    v.iter().map(|&x| x != 0).collect()
}

fn fill(
    reader: &Reader,
    pairs: &[(u64, u64)],
    cfg: &DepthTestConfig,
    mut b: PairBatch,
) -> Result<Filled, TrainError> {
    let set = reader.set();
    set.read_pairs(pairs, cfg, &mut b)?;
    let meta = pairs
        .iter()
        .map(|&(a, c)| -> Result<[Meta; 2], TrainError> {
            let m = |id: u64| -> Result<Meta, TrainError> {
                let i = set.info(id)?;
                Ok(Meta { key: i.key, metric: i.metric, has_depth: i.has_depth })
            };
            Ok([m(a)?, m(c)?])
        })
        .collect::<Result<_, _>>()?;
    Ok(Filled { b, meta })
}

/// `Reader.read_view_batch` (the method in `data.rs` forwards here).
pub fn read_view_batch<'py>(
    reader: &Reader,
    py: Python<'py>,
    pairs: Vec<(u64, u64)>,
    short: usize,
    rel_tol: f64,
    img: ImgFormat,
) -> PyResult<Bound<'py, PyDict>> {
    {
        let cfg = DepthTestConfig { rel_tol };
        let n = pairs.len();
        let mut b = PairBatch::new(short, n).map_err(|e| train_err(py, e))?;
        let (px, g) = (512 * short, 64 * (short / 8));
        b.rgb1 = pool::take(py, n * px * 3);
        b.rgb2 = pool::take(py, n * px * 3);
        b.points1 = pool::take(py, n * g * 3);
        b.points2 = pool::take(py, n * g * 3);
        b.corr_pixels = pool::take(py, n * g * 2);
        if img == ImgFormat::Float32 {
            b.img1 = pool::take(py, n * px * 3);
            b.img2 = pool::take(py, n * px * 3);
            b.normalise = true;
        }
        let threads = crate::threads::pool(py)?;
        let filled = py
            .allow_threads(|| threads.install(|| fill(reader, &pairs, &cfg, b)))
            .map_err(|e| train_err(py, e))?;
        let Filled { mut b, meta } = filled;
        let (rgb1, rgb2) = (std::mem::take(&mut b.rgb1), std::mem::take(&mut b.rgb2));
        let imgs: [pool::Buf; 2] = match img {
            ImgFormat::Float32 => {
                pool::give(py, pool::Buf::U8(rgb1));
                pool::give(py, pool::Buf::U8(rgb2));
                [
                    pool::Buf::F32(std::mem::take(&mut b.img1)),
                    pool::Buf::F32(std::mem::take(&mut b.img2)),
                ]
            }
            ImgFormat::Uint8 => [pool::Buf::U8(rgb1), pool::Buf::U8(rgb2)],
        };
        let [img1, img2] = imgs;
        let d = PyDict::new(py);
        let small = |v: Vec<f32>, shape: &[usize]| -> PyResult<Bound<'py, PyAny>> {
            Ok(v.into_pyarray(py).reshape(shape.to_vec())?.into_any())
        };
        let sides = [
            (1, img1, &b.size1, b.points1, &b.valid1, &b.k1, &b.world_from_cam1),
            (2, img2, &b.size2, b.points2, &b.valid2, &b.k2, &b.world_from_cam2),
        ];
        for (j, img, size, points, valid, k, pose) in sides {
            let j0 = j - 1;
            let arr = match img {
                pool::Buf::U8(v) => pool::array(py, v, &[n, 3 * px])?,
                pool::Buf::F32(v) => pool::array(py, v, &[n, 3 * px])?,
            };
            d.set_item(format!("img{j}"), arr)?;
            let shape: Vec<i32> =
                size.chunks_exact(2).flat_map(|s| [s[1] as i32, s[0] as i32]).collect();
            d.set_item(format!("true_shape{j}"), shape.into_pyarray(py).reshape(vec![n, 2])?)?;
            let kk: Vec<f32> = k.chunks_exact(4).flat_map(k33).collect();
            d.set_item(format!("camera_intrinsics{j}"), small(kk, &[n, 3, 3])?)?;
            d.set_item(format!("camera_pose{j}"), small(f32s(pose), &[n, 4, 4])?)?;
            d.set_item(format!("pts3d{j}"), pool::array(py, points, &[n, g, 3])?)?;
            d.set_item(
                format!("valid_mask{j}"),
                bools(valid).into_pyarray(py).reshape(vec![n, g])?,
            )?;
            let flag =
                |f: fn(&Meta) -> bool| -> Vec<bool> { meta.iter().map(|m| f(&m[j0])).collect() };
            d.set_item(format!("is_metric_scale{j}"), flag(|m| m.metric).into_pyarray(py))?;
            d.set_item(format!("has_depth{j}"), flag(|m| m.has_depth).into_pyarray(py))?;
            let keys: Vec<&str> = meta.iter().map(|m| m[j0].key.as_str()).collect();
            d.set_item(format!("instance{j}"), keys)?;
        }
        d.set_item("cam2_from_cam1", small(f32s(&b.cam2_from_cam1), &[n, 4, 4])?)?;
        d.set_item("corr_pixels", pool::array(py, b.corr_pixels, &[n, g, 2])?)?;
        let ok = bools(&b.corr_depth_ok);
        // overlap = depth-tested correspondences / valid view-1 points (0 without any).
        let overlap: Vec<f32> = ok
            .chunks_exact(g.max(1))
            .zip(b.valid1.chunks_exact(g.max(1)))
            .map(|(o, v)| {
                let nv = v.iter().filter(|&&x| x != 0).count();
                let no = o.iter().filter(|&&x| x).count();
                if nv == 0 {
                    0.0
                } else {
                    (no as f64 / nv as f64) as f32
                }
            })
            .collect();
        d.set_item("corr_valid", ok.into_pyarray(py).reshape(vec![n, g])?)?;
        d.set_item("overlap", overlap.into_pyarray(py))?;
        d.set_item("has_corr", bools(&b.has_points).into_pyarray(py))?;
        d.set_item("ids", b.ids.into_pyarray(py).reshape(vec![n, 2])?)?;
        Ok(d)
    }
}

/// `_rust_read_pairs_loop(reader, batches, short, rel_tol=0.05)`: the benchmark reference
/// (scripts/bench_python.sh): the Rust batch reader over `batches` into one reused
/// `PairBatch`, exactly as `geloc-train`'s `bench_reader` example times it, in this process
/// and with the GIL released; nothing is converted or returned but the number of pairs.
#[pyfunction]
#[pyo3(signature = (reader, batches, short, rel_tol=0.05))]
fn _rust_read_pairs_loop(
    py: Python<'_>,
    reader: &Bound<'_, Reader>,
    batches: Vec<Vec<(u64, u64)>>,
    short: usize,
    rel_tol: f64,
) -> PyResult<usize> {
    let cfg = DepthTestConfig { rel_tol };
    let cap = batches.iter().map(Vec::len).max().unwrap_or(0);
    let mut b = PairBatch::new(short, cap).map_err(|e| train_err(py, e))?;
    let set = reader.get().set();
    let threads = crate::threads::pool(py)?;
    py.allow_threads(|| {
        threads.install(|| {
            let mut n = 0;
            for chunk in &batches {
                set.read_pairs(chunk, &cfg, &mut b)?;
                n += b.len;
            }
            Ok(n)
        })
    })
    .map_err(|e| train_err(py, e))
}

/// Register `_rust_read_pairs_loop`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_rust_read_pairs_loop, m)?)?;
    Ok(())
}
