//! Bindings of incusreg-fit: `fit_atlas`, `atlas_template`.

use incusreg_fit::{FitError, FitOptions, Side, Template};
use incusreg_mesh::Mesh;
use numpy::PyArray2;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::{args, convert};

/// A bad segmentation or template is the caller's ValueError; a fit refused by its checks a
/// RuntimeError (its report is in the message's figures).
fn to_py_err(e: FitError) -> PyErr {
    match &e {
        FitError::Input(_) => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

fn mesh_from(names: (&str, &str), v: &Bound<'_, PyAny>, f: &Bound<'_, PyAny>) -> PyResult<Mesh> {
    let vertices = args::points3(names.0, v)?;
    let triangles = args::triangles(names.1, f)?;
    Mesh::new(vertices, triangles).map_err(|e| PyValueError::new_err(format!("{}: {e}", names.0)))
}

/// Fit the atlas-topology template to a patient's ossicles segmentation (V (n, 3) mm, F (m, 3),
/// any topology, CT frame), as `incusreg fit-atlas`: returns (V_atlas (2454, 3) float64 — the
/// template's vertex order, so its triangles are `atlas_template()[1]` — in the patient's CT
/// frame, report: dict with the keys of `fit-atlas --report`: surface_distance_mm, stretch,
/// alignment (side, scale), verdict, timings_ms, ...). `template`: (V, F) of an atlas-topology
/// mesh instead of the built-in mean shape; `side`: "right", "left" or "auto"; `scale`
/// multiplies V to reach millimetres. Raises ValueError for an unusable segmentation (open,
/// non-manifold, metres, a single bone, empty) and RuntimeError for a fit refused by its checks.
#[pyfunction]
#[pyo3(signature = (V, F, template=None, side="auto", scale=1.0))]
#[allow(non_snake_case)]
fn fit_atlas<'py>(
    py: Python<'py>,
    V: &Bound<'py, PyAny>,
    F: &Bound<'py, PyAny>,
    template: Option<(Bound<'py, PyAny>, Bound<'py, PyAny>)>,
    side: &str,
    scale: f64,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Py<PyAny>)> {
    let patient = mesh_from(("V", "F"), V, F)?;
    let template = match template {
        Some((tv, tf)) => Template::from_atlas_mesh(
            mesh_from(("template[0]", "template[1]"), &tv, &tf)?,
            "template",
        )
        .map_err(to_py_err)?,
        None => Template::builtin(),
    };
    let options = FitOptions {
        side: side.parse::<Side>().map_err(to_py_err)?,
        scale,
        ..FitOptions::default()
    };
    let fit = py
        .detach(|| incusreg_fit::fit_atlas(&patient, &template, &options, &mut |_| {}))
        .map_err(to_py_err)?;
    let report = incusreg_io::to_string_pretty(
        &serde_json::to_value(&fit.report).map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
    )
    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let report = py
        .import("json")?
        .call_method1("loads", (report,))?
        .unbind();
    Ok((convert::points3_array(py, &fit.mesh.vertices), report))
}

/// The built-in atlas-topology template (V (2454, 3) mm, F int64): the mean shape of the three
/// shared cases, a right ear; F is the triangles of every mesh `fit_atlas` returns.
#[pyfunction]
fn atlas_template<'py>(py: Python<'py>) -> (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>) {
    let t = Template::builtin();
    (
        convert::points3_array(py, &t.mesh.vertices),
        convert::triangles_array(py, &t.mesh.triangles),
    )
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(fit_atlas, m)?)?;
    m.add_function(wrap_pyfunction!(atlas_template, m)?)?;
    Ok(())
}
