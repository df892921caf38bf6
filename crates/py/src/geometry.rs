//! Geometry for a GCR training step: 3D-2D correspondences under any relative pose and
//! weighted RANSAC PnP (`geloc-corr3d2d`), one problem or a list of problems, GIL released.

use geloc_core::{Cam2FromCam1, DepthMap, Intrinsics};
use geloc_corr3d2d::{
    gt_correspondences, problem_seed, project_to_view2, solve, DepthTestConfig, GridPoints, Mode,
    PnpInput, PnpOutcome, RansacConfig,
};
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::arrays::{floats, intrinsics, pose, rows16, rows_of};
use crate::geloc_err;

/// One correspondence problem after validation.
struct CorrProblem {
    grid: GridPoints,
    k2: Intrinsics,
    pose: Cam2FromCam1,
    width: usize,
    height: usize,
    depth2: Option<DepthMap>,
    shape: Vec<usize>,
}

fn corr_problem(
    points: &Bound<'_, PyAny>,
    k2: &Bound<'_, PyAny>,
    c21: &Bound<'_, PyAny>,
    width: usize,
    height: usize,
    depth2: Option<&Bound<'_, PyAny>>,
) -> PyResult<CorrProblem> {
    let p = floats("points", points)?;
    let shape = match p.shape.as_slice() {
        [_, 3] | [_, _, 3] => p.shape[..p.shape.len() - 1].to_vec(),
        s => {
            return Err(PyValueError::new_err(format!(
                "points: expected shape (N, 3) or (H, W, 3), got {s:?}"
            )))
        }
    };
    let pts: Vec<[f64; 3]> = p.data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let valid = pts.iter().map(|q| q.iter().all(|v| v.is_finite())).collect();
    let pts = pts.into_iter().map(|q| if q[0].is_finite() { q } else { [0.0; 3] }).collect();
    let (rows, cols) = if shape.len() == 2 { (shape[0], shape[1]) } else { (1, shape[0]) };
    let depth2 = match depth2 {
        None => None,
        Some(d) => {
            let a = floats("depth2", d)?;
            let [h, w] = a.shape.as_slice() else {
                return Err(PyValueError::new_err(format!(
                    "depth2: expected shape (H, W), got {:?}",
                    a.shape
                )));
            };
            if (*w, *h) != (width, height) {
                return Err(PyValueError::new_err(format!(
                    "depth2: shape ({h}, {w}) but width={width}, height={height}"
                )));
            }
            let v: Vec<f32> = a.data.iter().map(|&x| x as f32).collect();
            let (dm, _) = DepthMap::from_f32(*w, *h, v)
                .map_err(|e| PyValueError::new_err(format!("depth2: {e}")))?;
            Some(dm)
        }
    };
    Ok(CorrProblem {
        grid: GridPoints { rows, cols, points: pts, valid },
        k2: intrinsics("K2", k2)?,
        pose: pose("cam2_from_cam1", c21)?,
        width,
        height,
        depth2,
        shape,
    })
}

fn corr_solve(p: &CorrProblem, rel_tol: f64) -> Result<geloc_corr3d2d::Projections, String> {
    match &p.depth2 {
        Some(d) => gt_correspondences(&p.grid, &p.pose, &p.k2, d, &DepthTestConfig { rel_tol }),
        None => project_to_view2(&p.grid, &p.pose, &p.k2, p.width, p.height),
    }
    .map_err(|e| e.to_string())
}

fn corr_result<'py>(
    py: Python<'py>,
    p: &CorrProblem,
    r: geloc_corr3d2d::Projections,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let mut s2 = p.shape.clone();
    s2.push(2);
    let px: Vec<f64> = r.pixels.iter().flatten().copied().collect();
    d.set_item("pixels", px.into_pyarray(py).reshape(s2)?)?;
    d.set_item("depth", r.depth.into_pyarray(py).reshape(p.shape.clone())?)?;
    d.set_item("valid", r.valid.into_pyarray(py).reshape(p.shape.clone())?)?;
    Ok(d)
}

/// Project camera-1 points (N, 3) or (H, W, 3) (NaN = invalid) into camera 2.
///
/// Returns a dict of `pixels` (..., 2), `depth` (z in camera 2) and `valid` (bool: in front
/// of camera 2 and inside the `width x height` image; with `depth2` also depth-consistent
/// within `rel_tol`). Lists of problems (all arguments lists of equal length) return lists.
#[pyfunction]
#[pyo3(signature = (points, K2, cam2_from_cam1, width, height, depth2=None, rel_tol=0.05))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn correspondences_3d2d<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    K2: &Bound<'py, PyAny>,
    cam2_from_cam1: &Bound<'py, PyAny>,
    width: usize,
    height: usize,
    depth2: Option<&Bound<'py, PyAny>>,
    rel_tol: f64,
) -> PyResult<PyObject> {
    if !(rel_tol.is_finite() && rel_tol >= 0.0) {
        return Err(PyValueError::new_err(format!("rel_tol: {rel_tol} must be finite and >= 0")));
    }
    if let Ok(list) = points.downcast::<PyList>() {
        let ks = as_list("K2", K2, list.len())?;
        let ps = as_list("cam2_from_cam1", cam2_from_cam1, list.len())?;
        let ds = match depth2 {
            Some(d) => Some(as_list("depth2", d, list.len())?),
            None => None,
        };
        let mut probs = Vec::with_capacity(list.len());
        for i in 0..list.len() {
            let d = match &ds {
                Some(d) => Some(d.get_item(i)?),
                None => None,
            };
            probs.push(corr_problem(
                &list.get_item(i)?,
                &ks.get_item(i)?,
                &ps.get_item(i)?,
                width,
                height,
                d.as_ref(),
            )?);
        }
        let res: Vec<_> =
            py.allow_threads(|| probs.iter().map(|p| corr_solve(p, rel_tol)).collect());
        let out = PyList::empty(py);
        for (i, (p, r)) in probs.iter().zip(res).enumerate() {
            let r = r.map_err(|e| geloc_err(py, "SolverError", format!("problem {i}: {e}")))?;
            out.append(corr_result(py, p, r)?)?;
        }
        return Ok(out.into_any().unbind());
    }
    let p = corr_problem(points, K2, cam2_from_cam1, width, height, depth2)?;
    let r = py
        .allow_threads(|| corr_solve(&p, rel_tol))
        .map_err(|e| geloc_err(py, "SolverError", e))?;
    Ok(corr_result(py, &p, r)?.into_any().unbind())
}

fn as_list<'py>(name: &str, obj: &Bound<'py, PyAny>, n: usize) -> PyResult<Bound<'py, PyList>> {
    let l = obj.downcast::<PyList>().map_err(|_| {
        PyTypeError::new_err(format!("{name}: points is a list, so {name} must be a list too"))
    })?;
    if l.len() != n {
        return Err(PyValueError::new_err(format!("{name}: {} problems, points has {n}", l.len())));
    }
    Ok(l.clone())
}

/// One PnP problem after validation (owned buffers).
struct PnpProblem {
    points: Vec<[f64; 3]>,
    pixels: Vec<[f64; 2]>,
    weights: Vec<f64>,
    k: Intrinsics,
    prior: Option<Cam2FromCam1>,
}

fn pnp_problem(
    points3d: &Bound<'_, PyAny>,
    pixels: &Bound<'_, PyAny>,
    k: &Bound<'_, PyAny>,
    weights: Option<&Bound<'_, PyAny>>,
    prior: Option<&Bound<'_, PyAny>>,
) -> PyResult<PnpProblem> {
    let p = floats("points3d", points3d)?;
    let n = rows_of("points3d", &p, 3)?;
    let x = floats("pixels", pixels)?;
    let m = rows_of("pixels", &x, 2)?;
    if m != n {
        return Err(PyValueError::new_err(format!("pixels: {m} rows, points3d has {n}")));
    }
    let weights = match weights {
        Some(w) if !w.is_none() => {
            let w = floats("weights", w)?;
            if w.shape != [n] {
                return Err(PyValueError::new_err(format!(
                    "weights: expected shape ({n},), got {:?}",
                    w.shape
                )));
            }
            w.data
        }
        _ => vec![1.0 / n.max(1) as f64; n],
    };
    let prior = match prior {
        Some(p) if !p.is_none() => Some(pose("prior", p)?),
        _ => None,
    };
    Ok(PnpProblem {
        points: p.data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        pixels: x.data.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
        weights,
        k: intrinsics("K", k)?,
        prior,
    })
}

/// Result of `weighted_ransac_pnp`.
#[pyclass(frozen, module = "geloc")]
pub struct PnpResult {
    /// True when a pose was found.
    #[pyo3(get)]
    success: bool,
    /// `solved`, `not_applicable_too_few` or `not_applicable_no_hypothesis`.
    #[pyo3(get)]
    status: String,
    pose: Option<Vec<f64>>,
    inliers: Vec<bool>,
    /// Number of inliers.
    #[pyo3(get)]
    num_inliers: usize,
    /// Paper score `N_inliers + beta exp(-||[R|t] - P_reg||_F / tau)`.
    #[pyo3(get)]
    score: f64,
    /// Iterations run.
    #[pyo3(get)]
    iterations: usize,
    /// `max_iterations` or `confident` (empty when not solved).
    #[pyo3(get)]
    stop: String,
    /// Seed the problem was solved with.
    #[pyo3(get)]
    seed: u64,
}

#[pymethods]
impl PnpResult {
    /// The estimated `cam2_from_cam1` as a 4x4 float64 array (None when not solved).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        match &self.pose {
            Some(p) => Ok(Some(p.clone().into_pyarray(py).reshape([4, 4])?.into_any())),
            None => Ok(None),
        }
    }
    /// Inlier mask (bool, one per correspondence; all False when not solved).
    #[getter]
    fn inliers<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.inliers.clone().into_pyarray(py).into_any()
    }
    fn __repr__(&self) -> String {
        format!(
            "PnpResult(status={:?}, num_inliers={}, iterations={}, stop={:?})",
            self.status, self.num_inliers, self.iterations, self.stop
        )
    }
}

fn to_result(n: usize, seed: u64, o: PnpOutcome) -> PnpResult {
    match o {
        PnpOutcome::Solved(s) => PnpResult {
            success: true,
            status: "solved".into(),
            pose: Some(rows16(&s.pose)),
            inliers: s.inliers,
            num_inliers: s.num_inliers,
            score: s.score,
            iterations: s.iterations,
            stop: s.stop.as_str().into(),
            seed,
        },
        PnpOutcome::NotApplicable(na) => PnpResult {
            success: false,
            status: na.as_str().into(),
            pose: None,
            inliers: vec![false; n],
            num_inliers: 0,
            score: 0.0,
            iterations: 0,
            stop: String::new(),
            seed,
        },
    }
}

fn config(mode: &str, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<RansacConfig> {
    let mut c = match mode {
        "robust" => RansacConfig::robust(),
        "paper" => RansacConfig::paper(),
        m => {
            return Err(PyValueError::new_err(format!("mode: '{m}', expected 'robust' or 'paper'")))
        }
    };
    debug_assert!(matches!(c.mode, Mode::Robust | Mode::Paper));
    if let Some(d) = overrides {
        for (k, v) in d.iter() {
            let k: String = k.extract()?;
            match k.as_str() {
                "max_iterations" => c.max_iterations = v.extract()?,
                "min_iterations" => c.min_iterations = v.extract()?,
                "confidence" => c.confidence = v.extract()?,
                "sample_size" => c.sample_size = v.extract()?,
                "threshold_px" => c.threshold_px = v.extract()?,
                "beta" => c.beta = v.extract()?,
                "tau" => c.tau = v.extract()?,
                "min_correspondences" => c.min_correspondences = v.extract()?,
                "weight_tolerance" => c.weight_tolerance = v.extract()?,
                "prosac" => c.prosac = v.extract()?,
                "local_optimisation" => c.local_optimisation = v.extract()?,
                "final_refit" => c.final_refit = v.extract()?,
                "prior_hypothesis" => c.prior_hypothesis = v.extract()?,
                other => {
                    return Err(PyValueError::new_err(format!("unknown RANSAC option '{other}'")))
                }
            }
        }
    }
    Ok(c)
}

fn solve_one(p: &PnpProblem, cfg: &RansacConfig, seed: u64) -> Result<PnpResult, String> {
    let inp = PnpInput {
        points: &p.points,
        pixels: &p.pixels,
        weights: &p.weights,
        k: p.k,
        prior: p.prior,
    };
    solve(&inp, cfg, seed).map(|o| to_result(p.points.len(), seed, o)).map_err(|e| e.to_string())
}

/// Weighted RANSAC PnP (`mode="robust"` default, or `"paper"` = GeLoc3R algorithm 1).
///
/// `points3d` (N, 3) camera-1 points, `pixels` (N, 2) in camera 2, `K` (3, 3) or (4,),
/// `weights` (N,) summing to 1 (None = uniform), `prior` 4x4 / 3x4 `cam2_from_cam1` or None.
/// Extra keyword arguments override `RansacConfig` fields (e.g. `threshold_px=2.0`).
/// Lists of problems (points3d, pixels, K, weights, prior all lists) are solved in parallel;
/// problem i uses seed `problem_seed(seed, i)`, exactly as the Rust `solve_batch`.
#[pyfunction]
#[pyo3(signature = (points3d, pixels, K, weights=None, prior=None, mode="robust", seed=0, **options))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn weighted_ransac_pnp<'py>(
    py: Python<'py>,
    points3d: &Bound<'py, PyAny>,
    pixels: &Bound<'py, PyAny>,
    K: &Bound<'py, PyAny>,
    weights: Option<&Bound<'py, PyAny>>,
    prior: Option<&Bound<'py, PyAny>>,
    mode: &str,
    seed: u64,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<PyObject> {
    let cfg = config(mode, options)?;
    if let Ok(list) = points3d.downcast::<PyList>() {
        let n = list.len();
        let px = as_list("pixels", pixels, n)?;
        let ks = as_list("K", K, n)?;
        let ws = match weights {
            Some(w) if !w.is_none() => Some(as_list("weights", w, n)?),
            _ => None,
        };
        let ps = match prior {
            Some(p) if !p.is_none() => Some(as_list("prior", p, n)?),
            _ => None,
        };
        let mut probs = Vec::with_capacity(n);
        for i in 0..n {
            let w = ws.as_ref().map(|l| l.get_item(i)).transpose()?;
            let p = ps.as_ref().map(|l| l.get_item(i)).transpose()?;
            probs.push(
                pnp_problem(
                    &list.get_item(i)?,
                    &px.get_item(i)?,
                    &ks.get_item(i)?,
                    w.as_ref(),
                    p.as_ref(),
                )
                .map_err(|e| prefix(py, e, i))?,
            );
        }
        let threads = crate::threads::pool(py)?;
        let res: Vec<Result<PnpResult, String>> = py.allow_threads(|| {
            use rayon::prelude::*;
            threads.install(|| {
                probs
                    .par_iter()
                    .enumerate()
                    .map(|(i, p)| solve_one(p, &cfg, problem_seed(seed, i as u64)))
                    .collect()
            })
        });
        let out = PyList::empty(py);
        for (i, r) in res.into_iter().enumerate() {
            let r = r.map_err(|e| geloc_err(py, "SolverError", format!("problem {i}: {e}")))?;
            out.append(Py::new(py, r)?)?;
        }
        return Ok(out.into_any().unbind());
    }
    let p = pnp_problem(points3d, pixels, K, weights, prior)?;
    let r = py
        .allow_threads(|| solve_one(&p, &cfg, seed))
        .map_err(|e| geloc_err(py, "SolverError", e))?;
    Ok(Py::new(py, r)?.into_any())
}

fn prefix(py: Python<'_>, e: PyErr, i: usize) -> PyErr {
    let msg = format!("problem {i}: {}", e.value(py));
    if e.is_instance_of::<PyTypeError>(py) {
        PyTypeError::new_err(msg)
    } else {
        PyValueError::new_err(msg)
    }
}

/// The seed problem `index` of a batch seeded with `base_seed` is solved with.
#[pyfunction]
#[pyo3(name = "problem_seed")]
fn py_problem_seed(base_seed: u64, index: u64) -> u64 {
    problem_seed(base_seed, index)
}

/// Register the geometry functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(correspondences_3d2d, m)?)?;
    m.add_function(wrap_pyfunction!(weighted_ransac_pnp, m)?)?;
    m.add_function(wrap_pyfunction!(py_problem_seed, m)?)?;
    m.add_class::<PnpResult>()?;
    Ok(())
}
