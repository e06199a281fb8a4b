//! Shared conversions between numpy arrays and the core's types.

use numpy::{PyArrayLike2, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// An (n, 3) array of any numeric dtype as f64 rows.
pub fn points3(name: &str, a: PyArrayLike2<'_, f64, numpy::AllowTypeChange>) -> PyResult<Vec<[f64; 3]>> {
    let a = a.as_array();
    if a.ncols() != 3 {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (n, 3), got {:?}",
            a.shape()
        )));
    }
    Ok(a.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect())
}

/// An (m, 3) integer array of triangle indices as u32 rows, rejecting negative values.
pub fn triangles(a: PyArrayLike2<'_, i64, numpy::AllowTypeChange>) -> PyResult<Vec<[u32; 3]>> {
    let a = a.as_array();
    if a.ncols() != 3 {
        return Err(PyValueError::new_err(format!(
            "F must have shape (m, 3), got {:?}",
            a.shape()
        )));
    }
    a.rows()
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            let mut t = [0u32; 3];
            for k in 0..3 {
                t[k] = u32::try_from(r[k]).map_err(|_| {
                    PyValueError::new_err(format!("F[{i}] has an invalid vertex index {}", r[k]))
                })?;
            }
            Ok(t)
        })
        .collect()
}

/// A 3×3 f64 matrix from a (3, 3) array.
pub fn matrix3(name: &str, a: PyReadonlyArray2<'_, f64>) -> PyResult<nalgebra::Matrix3<f64>> {
    let a = a.as_array();
    if a.shape() != [3, 3] {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (3, 3), got {:?}",
            a.shape()
        )));
    }
    Ok(nalgebra::Matrix3::from_fn(|i, j| a[[i, j]]))
}
