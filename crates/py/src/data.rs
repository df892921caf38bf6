//! `Reader`: a training-shard set (`geloc-train`) delivering pairs at a bucket as numpy
//! arrays with the GIL released, and `write_synthetic_set`: real training shards and a pair
//! table built from `geloc-synth` scenes by the same builder as `geloc build` (for tests and
//! benchmarks).

use std::path::PathBuf;

use geloc_corr3d2d::DepthTestConfig;
use geloc_pairs::table::{write_table, PairRow};
use geloc_shard::ShardError;
use geloc_synth::{Rig, Scene, SceneSpec};
use geloc_train::synthetic::{SynthScene, SynthSource};
use geloc_train::{build, BuildOptions, PairBatch, TrainError, TrainSet, SHORT_SIDES};
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::rows16;
use crate::geloc_err;
use crate::pool;

/// The geloc exception class of a reader error.
pub fn train_err(py: Python<'_>, e: TrainError) -> PyErr {
    let class = match &e {
        TrainError::Jpeg { .. } | TrainError::BadRecord { .. } => "CorruptRecordError",
        TrainError::Shard(ShardError::ChecksumMismatch { .. }) => "CorruptRecordError",
        TrainError::Shard(_) | TrainError::WrongSchema { .. } => "ShardError",
        TrainError::NoSuchView(_) => "KeyNotFoundError",
        _ => "GelocError",
    };
    geloc_err(py, class, e.to_string())
}

/// A training-shard set opened from its manifest (record checksums verified on every read).
#[pyclass(frozen, module = "geloc")]
pub struct Reader {
    set: TrainSet,
}

impl Reader {
    /// The training-shard set.
    pub fn set(&self) -> &TrainSet {
        &self.set
    }
}

fn arr<'py, T: numpy::Element>(
    py: Python<'py>,
    v: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(v.into_pyarray(py).reshape(shape.to_vec())?.into_any())
}

#[pymethods]
impl Reader {
    /// Open `manifest` (a `manifest.json` or its directory).
    #[new]
    fn new(py: Python<'_>, manifest: PathBuf) -> PyResult<Self> {
        let set = py.allow_threads(|| TrainSet::open(&manifest)).map_err(|e| train_err(py, e))?;
        Ok(Self { set })
    }

    /// Number of views.
    fn __len__(&self) -> usize {
        self.set.len() as usize
    }

    /// Global id of a view key `dataset/scene/frame`, or None.
    fn find(&self, key: &str) -> Option<u64> {
        self.set.find(key)
    }

    /// Shard file paths, in id order.
    fn shard_paths(&self) -> Vec<PathBuf> {
        self.set.shard_set().shards().iter().map(|s| s.path().to_path_buf()).collect()
    }

    /// (shard index, record index within the shard) of view `id`.
    fn locate(&self, id: u64) -> Option<(usize, u64)> {
        self.set.shard_set().locate(id)
    }

    /// Pair (id1, id2) at bucket short side `short`: a dict of numpy arrays (see the
    /// package docs) with ground-truth correspondences of view 1's grid in view 2.
    #[pyo3(signature = (id1, id2, short, rel_tol=0.05))]
    fn pair<'py>(
        &self,
        py: Python<'py>,
        id1: u64,
        id2: u64,
        short: usize,
        rel_tol: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let cfg = DepthTestConfig { rel_tol };
        let p = py
            .allow_threads(|| self.set.pair(id1, id2, short, &cfg))
            .map_err(|e| train_err(py, e))?;
        let d = PyDict::new(py);
        for (i, v) in [(1, p.view1), (2, p.view2)] {
            let (w, h) = (v.crop.width, v.crop.height);
            d.set_item(format!("key{i}"), &v.info.key)?;
            d.set_item(format!("id{i}"), v.info.id)?;
            d.set_item(format!("rgb{i}"), arr(py, v.rgb, &[h, w, 3])?)?;
            let pts: Vec<f32> = v.points.iter().flatten().copied().collect();
            d.set_item(format!("points{i}"), arr(py, pts, &[v.rows, v.cols, 3])?)?;
            d.set_item(format!("valid{i}"), arr(py, v.valid, &[v.rows, v.cols])?)?;
            d.set_item(format!("k{i}"), arr(py, vec![v.k.fx, v.k.fy, v.k.cx, v.k.cy], &[4])?)?;
            d.set_item(
                format!("world_from_cam{i}"),
                arr(py, v.info.world_from_cam_rows.to_vec(), &[4, 4])?,
            )?;
            d.set_item(format!("metric{i}"), v.info.metric)?;
            d.set_item(format!("has_depth{i}"), v.info.has_depth)?;
        }
        d.set_item("cam2_from_cam1", arr(py, rows16(&p.cam2_from_cam1), &[4, 4])?)?;
        d.set_item("cam1_from_cam2", arr(py, rows16(&p.cam1_from_cam2), &[4, 4])?)?;
        match p.corr {
            Some(c) => {
                let px: Vec<f32> = c.pixels.iter().flatten().copied().collect();
                let n = c.in_image.len();
                d.set_item("corr_pixels", arr(py, px, &[n, 2])?)?;
                d.set_item("corr_in_image", arr(py, c.in_image, &[n])?)?;
                d.set_item("corr_depth_ok", arr(py, c.depth_ok, &[n])?)?;
            }
            None => d.set_item("corr_pixels", py.None())?,
        }
        Ok(d)
    }

    /// Batched read of `pairs` [(id1, id2), ...] at short side `short` (the Rust batch
    /// reader, parallel decode): a dict of arrays with a leading batch axis.
    #[pyo3(signature = (pairs, short, rel_tol=0.05))]
    fn read_pairs<'py>(
        &self,
        py: Python<'py>,
        pairs: Vec<(u64, u64)>,
        short: usize,
        rel_tol: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let cfg = DepthTestConfig { rel_tol };
        let n = pairs.len();
        let (px, g) = (512 * short, 64 * (short / 8));
        let mut b = PairBatch::new(short, n).map_err(|e| train_err(py, e))?;
        // The large outputs in recycled buffers (crate::pool); the reader overwrites them.
        b.rgb1 = pool::take(py, n * px * 3);
        b.rgb2 = pool::take(py, n * px * 3);
        b.points1 = pool::take(py, n * g * 3);
        b.points2 = pool::take(py, n * g * 3);
        b.corr_pixels = pool::take(py, n * g * 2);
        let threads = crate::threads::pool(py)?;
        py.allow_threads(|| threads.install(|| self.set.read_pairs(&pairs, &cfg, &mut b)))
            .map_err(|e| train_err(py, e))?;
        let d = PyDict::new(py);
        d.set_item("rgb1", pool::array(py, b.rgb1, &[n, px * 3])?)?;
        d.set_item("rgb2", pool::array(py, b.rgb2, &[n, px * 3])?)?;
        d.set_item("size1", arr(py, b.size1, &[n, 2])?)?;
        d.set_item("size2", arr(py, b.size2, &[n, 2])?)?;
        d.set_item("points1", pool::array(py, b.points1, &[n, g, 3])?)?;
        d.set_item("points2", pool::array(py, b.points2, &[n, g, 3])?)?;
        d.set_item("valid1", arr(py, b.valid1, &[n, g])?)?;
        d.set_item("valid2", arr(py, b.valid2, &[n, g])?)?;
        d.set_item("k1", arr(py, b.k1, &[n, 4])?)?;
        d.set_item("k2", arr(py, b.k2, &[n, 4])?)?;
        d.set_item("cam2_from_cam1", arr(py, b.cam2_from_cam1, &[n, 4, 4])?)?;
        d.set_item("corr_pixels", pool::array(py, b.corr_pixels, &[n, g, 2])?)?;
        d.set_item("corr_depth_ok", arr(py, b.corr_depth_ok, &[n, g])?)?;
        d.set_item("ids", arr(py, b.ids, &[n, 2])?)?;
        Ok(d)
    }

    /// Batched read of `pairs` [(id1, id2), ...] at short side `short` in the dtypes of the
    /// DUSt3R view dicts, batch axis first (keys in the `.pyi` stub): what
    /// `PairDataset.__getitems__` slices its items from. The GIL is released while reading;
    /// every returned array is fresh (large ones in recycled memory, see
    /// `buffer_pool_stats`) and never written again by geloc. `img="float32"`: `img1` /
    /// `img2` are DUSt3R's normalised `(3, H, W)` float32 images, flattened per item;
    /// `img="uint8"`: the decoded `(H, W, 3)` bytes, flattened per item, unconverted.
    #[pyo3(signature = (pairs, short, rel_tol=0.05, img="float32"))]
    fn read_view_batch<'py>(
        &self,
        py: Python<'py>,
        pairs: Vec<(u64, u64)>,
        short: usize,
        rel_tol: f64,
        img: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let img = crate::views::ImgFormat::parse(img)?;
        crate::views::read_view_batch(self, py, pairs, short, rel_tol, img)
    }
}

/// Write a synthetic training-shard set into `out` (`out/shards/manifest.json`) and its pair
/// table (`out/pairs.parquet`): `scenes` scenes of `frames` frames each (datasets `co3d`
/// with an orbit rig and `scannetpp` with an indoor rig, alternating), pairs (i, i + 1)
/// serving every bucket. Returns (manifest path, table path).
#[pyfunction]
#[pyo3(signature = (out, scenes=2, frames=6, seed=1, shard_bytes=400_000))]
fn write_synthetic_set(
    py: Python<'_>,
    out: PathBuf,
    scenes: usize,
    frames: usize,
    seed: u64,
    shard_bytes: u64,
) -> PyResult<(PathBuf, PathBuf)> {
    if !(1..=64).contains(&scenes) || !(2..=256).contains(&frames) {
        return Err(PyValueError::new_err("scenes must be in 1..=64 and frames in 2..=256"));
    }
    let res = py.allow_threads(|| -> Result<(PathBuf, PathBuf), String> {
        let mut src = SynthSource::default();
        for i in 0..scenes {
            let (dataset, rig) =
                if i % 2 == 0 { ("co3d", Rig::Orbit) } else { ("scannetpp", Rig::Indoor) };
            let spec = SceneSpec::new(rig, frames, 640, 480, seed + i as u64);
            let data = Scene::generate(&spec).map_err(|e| e.to_string())?;
            src.scenes.push(SynthScene {
                dataset: dataset.into(),
                scene: format!("scene{i:02}"),
                data,
                has_depth: true,
                metric: true,
            });
        }
        let pairs = src.chain_pairs(1, &SHORT_SIDES);
        let shards = out.join("shards");
        let mut opts = BuildOptions::default();
        opts.set.target_shard_bytes = shard_bytes;
        opts.set.fsync = false;
        build(&src, &pairs, &shards, &opts).map_err(|e| e.to_string())?;
        let mut rows: Vec<PairRow> = pairs
            .0
            .iter()
            .filter_map(|p| {
                let (d, s, fa) = geloc_train::source::split_key(&p.a).ok()?;
                let (_, _, fb) = geloc_train::source::split_key(&p.b).ok()?;
                Some(PairRow {
                    dataset: d.into(),
                    split: "train".into(),
                    scene: s.into(),
                    view_a: fa.into(),
                    view_b: fb.into(),
                    overlap_ab: f64::NAN,
                    overlap_ba: f64::NAN,
                    corr_ab: 0,
                    corr_ba: 0,
                    buckets: 0x1f,
                    source: "mined".into(),
                    rotation_deg: f64::NAN,
                    baseline: f64::NAN,
                    score: f64::NAN,
                })
            })
            .collect();
        let table = out.join("pairs.parquet");
        write_table(&table, &mut rows).map_err(|e| e.to_string())?;
        Ok((shards.join(geloc_shard::MANIFEST_NAME), table))
    });
    res.map_err(|e| geloc_err(py, "GelocError", e))
}

/// Register `Reader` and `write_synthetic_set`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Reader>()?;
    m.add_function(wrap_pyfunction!(write_synthetic_set, m)?)?;
    Ok(())
}
