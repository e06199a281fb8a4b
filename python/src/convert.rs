//! Shared conversions between numpy arrays and the core's types.

use numpy::{PyArrayLike2, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// An (n, 3) array of any numeric dtype as f64 rows.
pub fn points3(
    name: &str,
    a: PyArrayLike2<'_, f64, numpy::AllowTypeChange>,
) -> PyResult<Vec<[f64; 3]>> {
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

/// f64 rows (vertices, points) as an (n, 3) float64 array.
pub fn points3_array<'py>(py: Python<'py>, rows: &[[f64; 3]]) -> Bound<'py, numpy::PyArray2<f64>> {
    use numpy::IntoPyArray;
    ndarray::Array2::from_shape_vec((rows.len(), 3), rows.as_flattened().to_vec())
        .expect("n rows of 3")
        .into_pyarray(py)
}

/// u32 triangles as an (m, 3) int64 array (numpy's default index type).
pub fn triangles_array<'py>(
    py: Python<'py>,
    tris: &[[u32; 3]],
) -> Bound<'py, numpy::PyArray2<i64>> {
    use numpy::IntoPyArray;
    let flat: Vec<i64> = tris.as_flattened().iter().map(|&v| v as i64).collect();
    ndarray::Array2::from_shape_vec((tris.len(), 3), flat)
        .expect("m rows of 3")
        .into_pyarray(py)
}
