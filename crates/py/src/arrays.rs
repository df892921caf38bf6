//! numpy inputs: float32 or float64 arrays of a required shape, copied into f64 buffers, with
//! `TypeError` for a wrong dtype and `ValueError` for a wrong shape or non-finite values.

use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// A validated float array: its shape and its values in C order as f64.
#[derive(Debug, Clone)]
pub struct F64Array {
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, C order.
    pub data: Vec<f64>,
}

/// Read `obj` (named `name` in messages) as a float32 / float64 numpy array.
pub fn floats(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<F64Array> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        let shape = a.shape().to_vec();
        let data = a.as_array().iter().copied().collect();
        return Ok(F64Array { shape, data });
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        let shape = a.shape().to_vec();
        let data = a.as_array().iter().map(|&x| f64::from(x)).collect();
        return Ok(F64Array { shape, data });
    }
    let what = match obj.getattr("dtype") {
        Ok(d) => format!("a numpy array of dtype {d}"),
        Err(_) => format!("{}", obj.get_type().name()?),
    };
    Err(PyTypeError::new_err(format!(
        "{name}: expected a float32 or float64 numpy array, got {what}"
    )))
}

/// [`floats`] with shape `[n, cols]` (any n); returns n.
pub fn rows_of(name: &str, a: &F64Array, cols: usize) -> PyResult<usize> {
    match a.shape.as_slice() {
        [n, c] if *c == cols => Ok(*n),
        s => Err(PyValueError::new_err(format!("{name}: expected shape (N, {cols}), got {s:?}"))),
    }
}

/// Require an exact shape.
pub fn exact(name: &str, a: &F64Array, shape: &[usize]) -> PyResult<()> {
    if a.shape != shape {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {shape:?}, got {:?}",
            a.shape
        )));
    }
    Ok(())
}

/// Intrinsics from a 3x3 matrix or (fx, fy, cx, cy).
pub fn intrinsics(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<geloc_core::Intrinsics> {
    let a = floats(name, obj)?;
    let (fx, fy, cx, cy) = match a.shape.as_slice() {
        [3, 3] => {
            let d = &a.data;
            if d[1] != 0.0 || d[3] != 0.0 || d[6] != 0.0 || d[7] != 0.0 || d[8] != 1.0 {
                return Err(PyValueError::new_err(format!(
                    "{name}: a 3x3 K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]"
                )));
            }
            (d[0], d[4], d[2], d[5])
        }
        [4] => (a.data[0], a.data[1], a.data[2], a.data[3]),
        s => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape (3, 3) or (4,), got {s:?}"
            )))
        }
    };
    geloc_core::Intrinsics::new(fx, fy, cx, cy)
        .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))
}

/// A rigid `cam2_from_cam1` from a 4x4 or 3x4 matrix `[R | t]`.
pub fn pose(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<geloc_core::Cam2FromCam1> {
    let a = floats(name, obj)?;
    let d = &a.data;
    match a.shape.as_slice() {
        [4, 4] | [3, 4] => {}
        s => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape (4, 4) or (3, 4), got {s:?}"
            )))
        }
    }
    if d.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!("{name}: contains NaN or inf")));
    }
    let r = nalgebra::Matrix3::new(d[0], d[1], d[2], d[4], d[5], d[6], d[8], d[9], d[10]);
    let t = nalgebra::Vector3::new(d[3], d[7], d[11]);
    geloc_core::Cam2FromCam1::from_rt(&r, &t)
        .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))
}

/// Row-major 4x4 of a transform.
pub fn rows16<A, B>(t: &geloc_core::Transform<A, B>) -> Vec<f64> {
    let m = t.matrix4();
    (0..16).map(|i| m[(i / 4, i % 4)]).collect()
}
