//! Bindings of incusreg-render: `render` (one mesh) and `render_scene` (several, z-buffered),
//! numpy in, numpy out, the GIL released while rasterizing.

use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{Attributes, Render, RenderError, RenderOptions, Roi, SceneMesh};
use ndarray::Array;
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::args;

fn to_py_err(e: RenderError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn intrinsics(k: &Bound<'_, PyAny>, size: (u32, u32)) -> PyResult<Intrinsics> {
    let k = args::matrix3("K", k)?;
    if size.0 == 0 || size.1 == 0 {
        return Err(to_py_err(RenderError::EmptyImage {
            width: size.0,
            height: size.1,
        }));
    }
    // The camera's own check (non-finite entries, skew, ranges), as solve_pnp and the Estimator
    // read K.
    Intrinsics::from_matrix(&k, size.0, size.1)
        .map_err(|e| PyValueError::new_err(format!("K: {e}")))
}

fn pose(r: &Bound<'_, PyAny>, t: &Bound<'_, PyAny>) -> PyResult<Pose> {
    let r = args::matrix3("R", r)?;
    let t = args::vector3("t", t)?;
    Pose::from_matrix_parts(&r, &t).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Per-vertex attributes, (n,) or (n, c), as f64 values and a channel count.
fn attributes(name: &str, a: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, usize)> {
    // Converted and copied below: a size the render could never hold is refused first.
    let values: u64 = args::shape(name, a)?.iter().map(|&n| n as u64).product();
    if values > incusreg_render::MAX_ATTRIBUTE_VALUES {
        return Err(PyValueError::new_err(format!(
            "{name} holds {values} values, more than a render takes ({})",
            incusreg_render::MAX_ATTRIBUTE_VALUES
        )));
    }
    let view = args::f64_array_ndim(name, a, &[1, 2], "(n,) or (n, c)")?;
    let channels = if view.ndim() == 1 { 1 } else { view.shape()[1] };
    Ok((view.iter().copied().collect(), channels))
}

fn roi_of(roi: Option<Bound<'_, PyAny>>) -> PyResult<Option<Roi>> {
    roi.map(|r| args::pixel_window("roi", &r).map(|(x, y, w, h)| Roi::new(x, y, w, h)))
        .transpose()
}

/// The result dict: numpy arrays of shape (h, w[, k]) over the window (buffers moved, not copied).
fn result_dict<'py>(
    py: Python<'py>,
    r: Render,
    with_mesh_id: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (h, w) = (r.height() as usize, r.width() as usize);
    let shape_err = |e: ndarray::ShapeError| PyValueError::new_err(e.to_string());
    let d = PyDict::new(py);
    let roi = r.roi();
    let c = r.channels();
    d.set_item(
        "mask",
        Array::from_shape_vec((h, w), r.mask())
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "face_id",
        Array::from_shape_vec((h, w), r.face_ids())
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    if with_mesh_id {
        d.set_item(
            "mesh_id",
            Array::from_shape_vec((h, w), r.mesh_ids())
                .map_err(shape_err)?
                .into_pyarray(py),
        )?;
    }
    let (depth, bary, attributes) = r.into_buffers();
    d.set_item(
        "depth",
        Array::from_shape_vec((h, w), depth)
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "barycentric",
        Array::from_shape_vec((h, w, 3), bary.into_flattened())
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    if c > 0 {
        d.set_item(
            "attributes",
            Array::from_shape_vec((h, w, c), attributes)
                .map_err(shape_err)?
                .into_pyarray(py),
        )?;
    } else {
        d.set_item("attributes", py.None())?;
    }
    d.set_item("roi", (roi.x, roi.y, roi.width, roi.height))?;
    Ok(d)
}

/// Render one mesh `(V, F)` at pose `(R, t)` (X_cam = R X + t, mm) with intrinsics `K` into an
/// image of `size = (width, height)`, or into the window `roi = (x, y, w, h)` of it.
///
/// Returns a dict of arrays over the window: `mask` (bool), `depth` (float32 camera z, 0 outside),
/// `face_id` (int32, −1 outside), `barycentric` (float32 (h, w, 3), perspective-correct),
/// `attributes` (float32 (h, w, c) interpolated from per-vertex `attributes` of shape (n,) or
/// (n, c), NaN outside; None without attributes) and `roi`.
#[pyfunction]
#[pyo3(name = "render", signature = (V, F, K, R, t, size, attributes=None, roi=None))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn render_py<'py>(
    py: Python<'py>,
    V: &Bound<'py, PyAny>,
    F: &Bound<'py, PyAny>,
    K: &Bound<'py, PyAny>,
    R: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    size: (u32, u32),
    attributes: Option<Bound<'py, PyAny>>,
    roi: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let vertices = args::points3("V", V)?;
    let triangles = args::triangles("F", F)?;
    let camera = intrinsics(K, size)?;
    let roi = roi_of(roi)?;
    let pose = pose(R, t)?;
    let attrs = attributes
        .map(|a| self::attributes("attributes", &a))
        .transpose()?;
    let r = py
        .detach(|| {
            let mut m = SceneMesh {
                vertices: &vertices,
                triangles: &triangles,
                pose,
                attributes: None,
            };
            if let Some((values, c)) = &attrs {
                m.attributes = Some(Attributes::f64(values, *c));
            }
            incusreg_render::render(&[m], &camera, roi, RenderOptions::default())
        })
        .map_err(to_py_err)?;
    result_dict(py, r, false)
}

/// Render several meshes, z-buffered against each other: `meshes` is a list of tuples
/// `(V, F, R, t, attributes_or_None)`; attributes, where given, must have the same channel count
/// (pixels of meshes without them are NaN). Returns the dict of `render` plus `mesh_id` (int32,
/// index into `meshes`, −1 outside).
#[pyfunction]
#[pyo3(signature = (meshes, K, size, roi=None))]
#[allow(non_snake_case)]
fn render_scene<'py>(
    py: Python<'py>,
    meshes: Bound<'py, PyList>,
    K: &Bound<'py, PyAny>,
    size: (u32, u32),
    roi: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let camera = intrinsics(K, size)?;
    let roi = roi_of(roi)?;
    type Owned = (
        Vec<[f64; 3]>,
        Vec<[u32; 3]>,
        Pose,
        Option<(Vec<f64>, usize)>,
    );
    let mut owned: Vec<Owned> = Vec::with_capacity(meshes.len());
    for (i, item) in meshes.iter().enumerate() {
        let tuple = item.cast::<PyTuple>().map_err(|_| {
            PyValueError::new_err(format!(
                "meshes[{i}] must be a tuple (V, F, R, t, attributes_or_None)"
            ))
        })?;
        if tuple.len() != 5 {
            return Err(PyValueError::new_err(format!(
                "meshes[{i}] has {} items; expected (V, F, R, t, attributes_or_None)",
                tuple.len()
            )));
        }
        // The argument's place in front, its error type (ValueError, TypeError) kept.
        let ctx =
            |e: PyErr| PyErr::from_type(e.get_type(py), format!("meshes[{i}]: {}", e.value(py)));
        let v = args::points3("V", &tuple.get_item(0)?).map_err(ctx)?;
        let f = args::triangles("F", &tuple.get_item(1)?).map_err(ctx)?;
        let p = pose(&tuple.get_item(2)?, &tuple.get_item(3)?).map_err(ctx)?;
        let a = tuple.get_item(4)?;
        let a = if a.is_none() {
            None
        } else {
            Some(attributes("attributes", &a).map_err(ctx)?)
        };
        owned.push((v, f, p, a));
    }
    let r = py
        .detach(|| {
            let scene: Vec<SceneMesh<'_>> = owned
                .iter()
                .map(|(v, f, p, a)| SceneMesh {
                    vertices: v,
                    triangles: f,
                    pose: *p,
                    attributes: a.as_ref().map(|(values, c)| Attributes::f64(values, *c)),
                })
                .collect();
            incusreg_render::render(&scene, &camera, roi, RenderOptions::default())
        })
        .map_err(to_py_err)?;
    result_dict(py, r, true)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(render_py, m)?)?;
    m.add_function(wrap_pyfunction!(render_scene, m)?)?;
    Ok(())
}
