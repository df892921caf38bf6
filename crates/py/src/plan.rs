//! `Plan`: a mixture (TOML or DUSt3R string) over pair tables, and the epoch plans of
//! `geloc-pairs` per epoch: rank slices of every global batch, resume checks. The Python
//! `BatchSampler` (geloc/sampler.py) is a thin iterator over [`Plan::rank_batch`].
//!
//! Pair indices: the rows of all tables are sorted (`geloc_pairs::table::sort_rows`) and
//! grouped by (dataset, split) in key order; index `i` is row `i` of that concatenation.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use geloc_pairs::plan::{parse_dust3r, Catalog, EpochPlan, Mixture};
use geloc_pairs::table::{catalog_from_rows, read_table, sort_rows, PairRow};
use geloc_pairs::PairsError;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::geloc_err;

/// How a plan was specified (kept for pickling).
#[derive(Debug, Clone)]
enum Spec {
    Toml(String),
    Dust3r(String),
}

/// A mixture over pair tables, planned per epoch.
#[pyclass(frozen, module = "geloc")]
pub struct Plan {
    spec: Spec,
    tables: Vec<PathBuf>,
    global_batch: u64,
    seed: Option<u64>,
    mixture: Mixture,
    catalog: Catalog,
    rows: Vec<PairRow>,
    /// Catalog key -> (first global index, rows).
    offsets: BTreeMap<(String, String), (u64, u64)>,
    cache: Mutex<Option<Arc<EpochPlan>>>,
}

fn plan_err(py: Python<'_>, e: PairsError) -> PyErr {
    geloc_err(py, "PlanError", e.to_string())
}

impl Plan {
    fn build(
        py: Python<'_>,
        spec: Spec,
        tables: Vec<PathBuf>,
        global_batch: u64,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        if global_batch == 0 {
            return Err(PyValueError::new_err("global_batch must be > 0"));
        }
        let mut mixture = match &spec {
            Spec::Toml(t) => Mixture::from_toml(t, "<toml>").map_err(|e| plan_err(py, e))?,
            Spec::Dust3r(s) => parse_dust3r(s).map_err(|e| plan_err(py, e))?,
        };
        if let Some(s) = seed {
            mixture.seed = s;
        }
        let mut rows = Vec::new();
        for t in &tables {
            rows.extend(py.allow_threads(|| read_table(t)).map_err(|e| plan_err(py, e))?);
        }
        sort_rows(&mut rows);
        let catalog = catalog_from_rows(&rows);
        let mut offsets = BTreeMap::new();
        let mut start = 0u64;
        for (k, v) in &catalog {
            offsets.insert(k.clone(), (start, v.masks.len() as u64));
            start += v.masks.len() as u64;
        }
        let plan = Self {
            spec,
            tables,
            global_batch,
            seed,
            mixture,
            catalog,
            rows,
            offsets,
            cache: Mutex::new(None),
        };
        plan.epoch_plan(py, 0)?;
        Ok(plan)
    }

    /// The plan of `epoch` (the last one is cached).
    pub fn epoch_plan(&self, py: Python<'_>, epoch: u64) -> PyResult<Arc<EpochPlan>> {
        if let Ok(c) = self.cache.lock() {
            if let Some(p) = c.as_ref().filter(|p| p.epoch() == epoch) {
                return Ok(p.clone());
            }
        }
        let p = py
            .allow_threads(|| {
                EpochPlan::new(&self.mixture, &self.catalog, epoch, self.global_batch)
            })
            .map_err(|e| plan_err(py, e))?;
        let p = Arc::new(p);
        if let Ok(mut c) = self.cache.lock() {
            *c = Some(p.clone());
        }
        Ok(p)
    }

    /// Global index of row `pair` of plan source `(dataset, split)`.
    fn global_index(&self, dataset: &str, split: &str, pair: u64) -> PyResult<u64> {
        let segs: Vec<(u64, u64)> = if split == "all" {
            self.offsets.iter().filter(|((d, _), _)| d == dataset).map(|(_, v)| *v).collect()
        } else {
            self.offsets.get(&(dataset.to_owned(), split.to_owned())).copied().into_iter().collect()
        };
        let mut p = pair;
        for (start, n) in segs {
            if p < n {
                return Ok(start + p);
            }
            p -= n;
        }
        Err(PyValueError::new_err(format!("pair {pair} outside source {dataset}/{split}")))
    }
}

#[pymethods]
impl Plan {
    /// A plan from a TOML mixture spec file and pair tables (parquet paths).
    #[staticmethod]
    #[pyo3(signature = (path, tables, global_batch, seed=None))]
    fn from_toml(
        py: Python<'_>,
        path: PathBuf,
        tables: Vec<PathBuf>,
        global_batch: u64,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path).map_err(|e| {
            geloc_err(py, "PlanError", format!("{}: cannot read: {e}", path.display()))
        })?;
        Self::build(py, Spec::Toml(text), tables, global_batch, seed)
    }

    /// A plan from a TOML mixture spec given as text.
    #[staticmethod]
    #[pyo3(signature = (text, tables, global_batch, seed=None))]
    fn from_toml_str(
        py: Python<'_>,
        text: String,
        tables: Vec<PathBuf>,
        global_batch: u64,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        Self::build(py, Spec::Toml(text), tables, global_batch, seed)
    }

    /// A plan from a DUSt3R mixture string (parsed, never evaluated).
    #[staticmethod]
    #[pyo3(signature = (string, tables, global_batch, seed=None))]
    fn from_dust3r(
        py: Python<'_>,
        string: String,
        tables: Vec<PathBuf>,
        global_batch: u64,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        Self::build(py, Spec::Dust3r(string), tables, global_batch, seed)
    }

    /// Pickle as (spec, tables, global batch, seed); the worker re-reads the tables.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let me = slf.get();
        let (ctor, text) = match &me.spec {
            Spec::Toml(t) => ("from_toml_str", t.clone()),
            Spec::Dust3r(s) => ("from_dust3r", s.clone()),
        };
        let f = slf.get_type().getattr(ctor)?;
        let args = (text, me.tables.clone(), me.global_batch, me.seed).into_pyobject(py)?;
        PyTuple::new(py, [f.into_any(), args.into_any()])
    }

    /// Pairs per global batch.
    #[getter]
    fn global_batch(&self) -> u64 {
        self.global_batch
    }

    /// The plan seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.mixture.seed
    }

    /// Bucket short sides of the mixture.
    #[getter]
    fn buckets(&self) -> Vec<usize> {
        self.mixture.buckets.iter().map(|b| b.short_side()).collect()
    }

    /// The canonical form of the mixture.
    #[getter]
    fn canonical(&self) -> String {
        self.mixture.canonical()
    }

    /// The plan hash (covers mixture, seed, global batch and tables; not the epoch).
    #[getter]
    fn hash(&self, py: Python<'_>) -> PyResult<u64> {
        Ok(self.epoch_plan(py, 0)?.hash())
    }

    /// Batches per epoch (the same for every rank).
    fn steps(&self, py: Python<'_>, epoch: u64) -> PyResult<u64> {
        Ok(self.epoch_plan(py, epoch)?.steps())
    }

    /// Rows in all pair tables (the index space of `pair_keys`).
    fn __len__(&self) -> usize {
        self.rows.len()
    }

    /// (dataset, scene, view_a, view_b) of pair index `index`.
    fn pair_keys(&self, index: u64) -> PyResult<(String, String, String, String)> {
        let r = usize::try_from(index).ok().and_then(|i| self.rows.get(i)).ok_or_else(|| {
            pyo3::exceptions::PyIndexError::new_err(format!(
                "pair index {index} out of range (0..{})",
                self.rows.len()
            ))
        })?;
        Ok((r.dataset.clone(), r.scene.clone(), r.view_a.clone(), r.view_b.clone()))
    }

    /// Rank `rank`'s slice of batch `step` of `epoch` for `world` ranks:
    /// (bucket short side, pair indices).
    fn rank_batch(
        &self,
        py: Python<'_>,
        epoch: u64,
        step: u64,
        rank: u64,
        world: u64,
    ) -> PyResult<(usize, Vec<u64>)> {
        let plan = self.epoch_plan(py, epoch)?;
        let b = plan.rank_batch(step, rank, world).map_err(|e| plan_err(py, e))?;
        let srcs = plan.sources();
        let mut out = Vec::with_capacity(b.items.len());
        for it in &b.items {
            let (d, s) = srcs.get(it.source).copied().unwrap_or(("", ""));
            out.push(self.global_index(d, s, it.pair)?);
        }
        Ok((b.bucket.short_side(), out))
    }

    /// Plan positions (epoch order) of rank `rank`'s slice of batch `step`.
    fn rank_positions(
        &self,
        py: Python<'_>,
        epoch: u64,
        step: u64,
        rank: u64,
        world: u64,
    ) -> PyResult<Vec<u64>> {
        let plan = self.epoch_plan(py, epoch)?;
        let b = plan.rank_batch(step, rank, world).map_err(|e| plan_err(py, e))?;
        Ok(b.items.iter().map(|i| i.position).collect())
    }

    /// Raise `PlanError` unless (plan_hash, epoch, step) belongs to this plan.
    fn check_resume(&self, py: Python<'_>, plan_hash: u64, epoch: u64, step: u64) -> PyResult<()> {
        let plan = self.epoch_plan(py, epoch)?;
        let st = geloc_pairs::plan::ResumeState { plan_hash, epoch, step };
        plan.check_resume(&st).map_err(|e| plan_err(py, e))
    }
}

/// Register `Plan`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Plan>()
}
