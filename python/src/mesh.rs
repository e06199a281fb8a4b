//! Bindings of incusreg-mesh: `load_mesh`, `save_mesh`, `ossicles_phantom`, `mesh_summary`.

use std::path::PathBuf;

use incusreg_mesh::{Mesh, MeshError, MeshSummary};
use numpy::PyArray2;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::args::{self, Axis};
use crate::convert;

/// OS failures become OSError (FileNotFoundError for a missing file), bad content ValueError;
/// the message names the file either way.
fn to_py_err(e: MeshError) -> PyErr {
    match &e {
        MeshError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        MeshError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

type Arrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>);

fn arrays<'py>(py: Python<'py>, mesh: &Mesh) -> Arrays<'py> {
    (
        convert::points3_array(py, &mesh.vertices),
        convert::triangles_array(py, &mesh.triangles),
    )
}

fn mesh_from(v: &Bound<'_, PyAny>, f: &Bound<'_, PyAny>) -> PyResult<Mesh> {
    let vertices = args::points3("V", v)?;
    let triangles = args::triangles("F", f)?;
    Mesh::new(vertices, triangles).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Read a mesh (.obj, .ply, .stl, .vtk or .mesh, by extension, any case) as (V (n, 3) float64,
/// F (m, 3) int64), vertices in the file's order and units (mm). Raises FileNotFoundError /
/// OSError when the file cannot be read and ValueError when its content is invalid; the message
/// names the file.
#[pyfunction]
fn load_mesh<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Arrays<'py>> {
    let mesh = py
        .detach(|| incusreg_mesh::read_mesh(&path))
        .map_err(to_py_err)?;
    Ok(arrays(py, &mesh))
}

/// Write (V, F) as .obj or .ply (binary little-endian, with per-vertex colours (n, 3) in
/// 0..=255 when given). Raises ValueError on invalid arrays, OSError when writing fails.
#[pyfunction]
#[pyo3(signature = (path, V, F, colors=None))]
#[allow(non_snake_case)]
fn save_mesh(
    py: Python<'_>,
    path: PathBuf,
    V: &Bound<'_, PyAny>,
    F: &Bound<'_, PyAny>,
    colors: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    let mut mesh = mesh_from(V, F)?;
    if let Some(c) = colors {
        let n = mesh.num_vertices();
        let c = args::f64_array("colors", c, &[Axis::Len(n), Axis::Len(3)])?;
        let rgb = c
            .rows()
            .into_iter()
            .enumerate()
            .map(|(i, r)| {
                let mut out = [0u8; 3];
                for k in 0..3 {
                    let why = if !(0.0..=255.0).contains(&r[k]) {
                        "is outside 0..=255"
                    } else if r[k].fract() != 0.0 {
                        "is not a whole number"
                    } else {
                        ""
                    };
                    if !why.is_empty() {
                        return Err(PyValueError::new_err(format!(
                            "colors[{i}] = {} {why}",
                            r[k]
                        )));
                    }
                    out[k] = r[k] as u8;
                }
                Ok(out)
            })
            .collect::<PyResult<Vec<_>>>()?;
        mesh.colors = Some(rgb);
    }
    py.detach(|| incusreg_mesh::write_mesh(&path, &mesh))
        .map_err(to_py_err)
}

/// The procedural ossicles phantom: one closed, manifold, genus-0 surface of ossicle size (mm).
#[pyfunction]
fn ossicles_phantom(py: Python<'_>) -> Arrays<'_> {
    let mesh = py.detach(incusreg_mesh::shapes::ossicles_phantom);
    arrays(py, &mesh)
}

/// What `incusreg mesh-info` reports for (V, F): vertices, triangles, edges, components, genus,
/// boundary_loops, closed, manifold, orientable, bbox_min_mm / bbox_max_mm, obtuse_fraction,
/// degenerate_triangles, ...
#[pyfunction]
#[allow(non_snake_case)]
fn mesh_summary<'py>(
    py: Python<'py>,
    V: &Bound<'py, PyAny>,
    F: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let mesh = mesh_from(V, F)?;
    let s = py.detach(|| MeshSummary::of(&mesh));
    let d = PyDict::new(py);
    d.set_item("vertices", s.vertices)?;
    d.set_item("triangles", s.triangles)?;
    d.set_item("edges", s.edges)?;
    d.set_item("unreferenced_vertices", s.unreferenced_vertices)?;
    d.set_item("components", s.components)?;
    d.set_item("euler_characteristic", s.euler_characteristic)?;
    d.set_item("genus", s.genus)?;
    d.set_item("component_genus", s.component_genus)?;
    d.set_item("boundary_loops", s.boundary_loops)?;
    d.set_item("closed", s.closed)?;
    d.set_item("manifold", s.manifold)?;
    d.set_item("orientable", s.orientable)?;
    d.set_item("consistently_oriented", s.consistently_oriented)?;
    if let Some((lo, hi)) = s.bounding_box {
        d.set_item("bbox_min_mm", lo.to_vec())?;
        d.set_item("bbox_max_mm", hi.to_vec())?;
    }
    d.set_item("surface_area_mm2", s.surface_area)?;
    d.set_item("obtuse_fraction", s.obtuse_fraction)?;
    d.set_item("degenerate_triangles", s.degenerate_triangles)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(save_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(ossicles_phantom, m)?)?;
    m.add_function(wrap_pyfunction!(mesh_summary, m)?)?;
    Ok(())
}
