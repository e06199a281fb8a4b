//! Bindings of incusreg-pnp: `solve_pnp` and `pose_errors`.

use incusreg_pnp::{Intrinsics, PnpOptions, Pose, RobustLoss};
use nalgebra::{Point2, Point3};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::args;

fn value_error(e: incusreg_pnp::PnpError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The pose `name` ("estimated", "ground-truth") from its arguments `(R name, R)`, `(t name, t)`.
fn pose(
    name: &str,
    (r_name, r): (&str, &Bound<'_, PyAny>),
    (t_name, t): (&str, &Bound<'_, PyAny>),
) -> PyResult<Pose> {
    let r = args::matrix3(r_name, r)?;
    let t = args::vector3(t_name, t)?;
    Pose::from_matrix_parts(&r, &t).map_err(|e| PyValueError::new_err(format!("{name} pose: {e}")))
}

fn intrinsics(k: &Bound<'_, PyAny>) -> PyResult<Intrinsics> {
    // The image size plays no part in solving or in the metrics.
    Intrinsics::from_matrix(&args::matrix3("K", k)?, 0, 0).map_err(value_error)
}

fn rotation_array<'py>(py: Python<'py>, p: &Pose) -> Bound<'py, PyArray2<f64>> {
    let r = p.rotation.matrix();
    let v: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..3).map(|j| r[(i, j)]).collect())
        .collect();
    PyArray2::from_vec2(py, &v).expect("3 rows of 3")
}

/// Pose ``X_cam = R X_obj + t`` (mm) from (n, 3) object points and (n, 2) pixel coordinates.
///
/// EPnP (Lepetit et al. 2009) then Levenberg-Marquardt on SO(3) x R^3; with ``ransac`` inside
/// RANSAC (MSAC scoring, adaptive iterations, LO, seeded PCG64). The mirrored pose of the
/// near-orthographic microscope is refined too and the lower cost kept. ``loss`` ("squared",
/// "huber", "cauchy"; scale ``loss_scale_px``, default threshold/2) applies to the final fit.
/// The GIL is released while solving.
///
/// Returns a dict, its keys those of a pose everywhere (``Estimator.estimate``, ``incusreg pose``'s
/// JSON): ``cam_R_m2c`` (3, 3) float64, ``cam_t_m2c`` (3,) float64 (mm), ``inliers`` (their
/// count), ``inlier_mask`` (n,) bool, ``inlier_ratio``, ``reprojection_rmse_px`` (over the
/// inliers), ``std_rot_deg``, ``std_t_mm`` (3,), ``std_centroid_mm`` (3,), ``iterations``
/// (RANSAC hypotheses, 0 without RANSAC), ``lm_iterations``, ``mirror_chosen``. Any numeric
/// dtypes in. Raises ValueError on bad input (naming the argument) or when no pose is found.
#[pyfunction]
#[pyo3(signature = (object_points, image_points, K, ransac=true, threshold_px=8.0, confidence=0.999,
                    max_iterations=1000, seed=0, loss="squared", loss_scale_px=None, sample_size=6,
                    disambiguate_mirror=true))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn solve_pnp<'py>(
    py: Python<'py>,
    object_points: &Bound<'py, PyAny>,
    image_points: &Bound<'py, PyAny>,
    K: &Bound<'py, PyAny>,
    ransac: bool,
    threshold_px: f64,
    confidence: f64,
    max_iterations: i64,
    seed: u64,
    loss: &str,
    loss_scale_px: Option<f64>,
    sample_size: i64,
    disambiguate_mirror: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let obj: Vec<Point3<f64>> = args::rows::<3>("object_points", object_points)?
        .into_iter()
        .map(Point3::from)
        .collect();
    let img: Vec<Point2<f64>> = args::rows::<2>("image_points", image_points)?
        .into_iter()
        .map(Point2::from)
        .collect();
    let k = intrinsics(K)?;
    let scale = loss_scale_px.unwrap_or(threshold_px / 2.0);
    let loss = match loss {
        "squared" | "linear" => RobustLoss::Squared,
        "huber" => RobustLoss::Huber { scale_px: scale },
        "cauchy" => RobustLoss::Cauchy { scale_px: scale },
        other => {
            return Err(PyValueError::new_err(format!(
                "loss must be 'squared', 'huber' or 'cauchy', got {other:?}"
            )));
        }
    };
    let count = |name: &str, v: i64| {
        usize::try_from(v)
            .map_err(|_| PyValueError::new_err(format!("{name} must be non-negative, got {v}")))
    };
    let max_iterations = count("max_iterations", max_iterations)?;
    let sample_size = count("sample_size", sample_size)?;
    let opts = PnpOptions {
        ransac,
        threshold_px,
        confidence,
        max_iterations,
        sample_size,
        seed,
        loss,
        disambiguate_mirror,
    };
    let res = py
        .detach(|| incusreg_pnp::solve_pnp(&obj, &img, &k, &opts))
        .map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("cam_R_m2c", rotation_array(py, &res.pose))?;
    let t = res.pose.translation;
    d.set_item("cam_t_m2c", PyArray1::from_vec(py, vec![t.x, t.y, t.z]))?;
    d.set_item("inliers", res.inlier_count)?;
    d.set_item("inlier_mask", PyArray1::from_vec(py, res.inliers.clone()))?;
    d.set_item("inlier_ratio", res.inlier_ratio)?;
    d.set_item("reprojection_rmse_px", res.rmse_px)?;
    d.set_item("std_rot_deg", res.std_rot_deg)?;
    d.set_item("std_t_mm", PyArray1::from_vec(py, res.std_t_mm.to_vec()))?;
    d.set_item(
        "std_centroid_mm",
        PyArray1::from_vec(py, res.std_centroid_mm.to_vec()),
    )?;
    d.set_item("iterations", res.iterations)?;
    d.set_item("lm_iterations", res.lm_iterations)?;
    d.set_item("mirror_chosen", res.mirror_chosen)?;
    Ok(d)
}

/// Errors of (R, t) against (R_gt, t_gt), the keys of ``incusreg eval``'s ``pose_errors``
/// (docs/model_contract.md, "Outputs"): ``rotation_deg``; at the centroid of ``points`` (the
/// origin without them) the signed camera-frame errors ``dx_mm``, ``dy_mm``, ``dz_mm`` and
/// ``dz_percent`` (of the true depth), ``translation_norm_mm``; ``raw_translation_norm_mm``
/// = |t - t_gt|; with ``points`` ``add_mm``, ``adds_mm``, ``mssd_mm`` (else None), with ``points``
/// and ``K`` also ``mspd_px``; and ``centroid`` (3,). Raises ValueError on bad input.
#[pyfunction]
#[pyo3(signature = (R, t, R_gt, t_gt, points=None, K=None))]
#[allow(non_snake_case)]
fn pose_errors<'py>(
    py: Python<'py>,
    R: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    R_gt: &Bound<'py, PyAny>,
    t_gt: &Bound<'py, PyAny>,
    points: Option<&Bound<'py, PyAny>>,
    K: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let est = pose("estimated", ("R", R), ("t", t))?;
    let gt = pose("ground-truth", ("R_gt", R_gt), ("t_gt", t_gt))?;
    let pts: Option<Vec<Point3<f64>>> = match points {
        Some(p) => Some(
            args::rows::<3>("points", p)?
                .into_iter()
                .map(Point3::from)
                .collect(),
        ),
        None => None,
    };
    let k = match K {
        Some(k) => Some(intrinsics(k)?),
        None => None,
    };
    let e = py
        .detach(|| incusreg_pnp::pose_errors(&est, &gt, pts.as_deref(), k.as_ref()))
        .map_err(value_error)?;
    let d = py
        .import("json")?
        .call_method1("loads", (e.to_json().to_string(),))?
        .cast_into::<PyDict>()?;
    d.set_item(
        "centroid",
        PyArray1::from_vec(py, e.centroid.coords.as_slice().to_vec()),
    )?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(solve_pnp, m)?)?;
    m.add_function(wrap_pyfunction!(pose_errors, m)?)?;
    Ok(())
}
