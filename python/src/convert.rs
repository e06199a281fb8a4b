//! The core's types as numpy arrays (the arguments' direction is `args`).

use pyo3::prelude::*;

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
