//! Bindings of incusreg-infer: `Estimator` (frame → pose) and `coordmap_id`.

use std::path::PathBuf;

use incusreg_infer::prior::{Side, ViewingPrior};
use incusreg_infer::score::DepthPrior;
use incusreg_infer::{
    AtlasMap, BBox, Estimator as CoreEstimator, EstimatorOptions, EstimatorSettings, Hint,
    InferError, Mask, ModelSource, Patient, PriorSource, RefineMode, RgbImage, SessionOptions,
};
use incusreg_mesh::Mesh;
use incusreg_pnp::Intrinsics;
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::args::{self, Axis};
use crate::convert;

/// ValueError for bad input, RuntimeError for a failure at run time; errors about an option
/// name its keyword.
pub(crate) fn to_py(e: InferError) -> PyErr {
    match &e {
        InferError::MissingBuiltin { option, .. } => {
            PyValueError::new_err(format!("{e}; pass {option}=PATH"))
        }
        InferError::NeedsRefinement { option, why } => PyValueError::new_err(format!(
            "{} needs refine=\"fast\" or \"thorough\" ({why})",
            keyword(option)
        )),
        _ if e.is_input() => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

/// The keyword of a library option where the binding names it otherwise.
fn keyword(option: &str) -> &str {
    match option {
        "depth" => "depth_mm",
        other => other,
    }
}

/// `json.loads` of the core's JSON, written by the CLI's writer: the dict has exactly the fields
/// of the CLI's JSON, and a NaN or infinity is refused naming its field, as there.
pub(crate) fn json_to_py(py: Python<'_>, doc: &serde_json::Value) -> PyResult<Py<PyAny>> {
    let text = incusreg_io::to_string(doc).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// The ONNX Runtime session options of the running interpreter, whose environment holds the
/// onnxruntime wheel's library.
pub(crate) fn session(py: Python<'_>) -> PyResult<SessionOptions> {
    let prefix: String = py.import("sys")?.getattr("prefix")?.extract()?;
    Ok(SessionOptions {
        intra_threads: None,
        python_prefixes: vec![PathBuf::from(prefix)],
    })
}

/// The pipeline's settings from the keywords the `Estimator` and the `Tracker` share (the
/// options of `incusreg pose`); `refine` and `prior` by name.
#[allow(clippy::too_many_arguments)]
pub(crate) fn settings(
    threads: Option<usize>,
    mask_threshold: f32,
    uv_tolerance: f64,
    tta: bool,
    refine: &str,
    prior: &str,
    locate_candidates: usize,
    silhouette_weight: f64,
    mask_is_silhouette: bool,
    visible_silhouette: bool,
    prior_weight: f64,
    refine_top: usize,
    rendered_beyond_weight: f64,
) -> PyResult<EstimatorSettings> {
    Ok(EstimatorSettings {
        threads,
        mask_threshold,
        uv_tolerance,
        tta,
        refine: refine.parse::<RefineMode>().map_err(to_py)?,
        prior: prior.parse::<PriorSource>().map_err(to_py)?,
        prior_weight,
        refine_top,
        silhouette_weight,
        rendered_beyond_weight,
        visible_silhouette,
        locate_candidates,
        mask_is_silhouette,
    })
}

/// The core estimator with `options`: the networks and map at the paths given, else the
/// built-in ones (the GIL released while the networks load).
pub(crate) fn load(
    py: Python<'_>,
    options: EstimatorOptions,
    model: Option<PathBuf>,
    locator: Option<PathBuf>,
    map: Option<PathBuf>,
) -> PyResult<CoreEstimator> {
    let coordmap = match model {
        Some(p) => ModelSource::File(p),
        None => CoreEstimator::builtin_coordmap().map_err(to_py)?,
    };
    let map = match map {
        Some(p) => (AtlasMap::read(&p).map_err(to_py)?, p.display().to_string()),
        None => CoreEstimator::builtin_map().map_err(to_py)?,
    };
    py.detach(|| CoreEstimator::new(&coordmap, locator.map(ModelSource::File), map, options))
        .map_err(to_py)
}

/// The frame → pose estimator: the coordinate-map network, the locator (loaded on first use) and
/// the atlas map, loaded once and reused.
///
/// `model` / `locator` / `map`: paths overriding the built-in coordinate-map network, locator
/// network and atlas map; `threads`: ONNX Runtime threads per operator. The other options are
/// those of `incusreg pose` (`--mask-threshold` is `mask_threshold`; `incusreg pose --help`
/// says what each does), with the same defaults: `tta`: average the coordinate-map network
/// over the 8 rotations and flips of the crop; `refine`: "off", "fast" or "thorough"
/// render-and-compare selection among pose hypotheses (the result then has a `hypothesis`
/// entry), or "region": "fast", then the frame's own colours along the mesh's contour (the
/// result then has a `region_term` entry too); `prior`: "model" (the viewing prior in the model's metadata) or "off";
/// `locate_candidates`: without a mask or bbox, how many of the locator's blobs may be tried,
/// most confident first, until the coordinate-map network sees an incus in the crop;
/// `mask_is_silhouette`: with a `mask`, take it as the visible incus instead of only
/// restricting the network's pixels to it; `visible_silhouette`: with a model that predicts
/// the amodal silhouette (the incus hidden by tissue or not), compare the render with its
/// visibility instead. Tuning: `silhouette_weight` (the refinement's contour term; 0 refines
/// on (μ, ν) alone), `prior_weight`, `refine_top`, `rendered_beyond_weight`,
/// `mask_threshold`, `uv_tolerance`. ValueError names an option out of its range.
#[pyclass(module = "incusreg._incusreg")]
struct Estimator {
    core: CoreEstimator,
    /// The last mesh prepared (vertices, triangles) and its index, reused while they repeat.
    patient: Option<Patient>,
}

#[pymethods]
impl Estimator {
    #[new]
    #[pyo3(signature = (model=None, locator=None, map=None, threads=None, mask_threshold=0.5, uv_tolerance=0.01, tta=false, refine="off", prior="model", locate_candidates=3, silhouette_weight=1.0, mask_is_silhouette=false, visible_silhouette=false, prior_weight=0.05, refine_top=1, rendered_beyond_weight=1.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: Option<PathBuf>,
        locator: Option<PathBuf>,
        map: Option<PathBuf>,
        threads: Option<usize>,
        mask_threshold: f32,
        uv_tolerance: f64,
        tta: bool,
        refine: &str,
        prior: &str,
        locate_candidates: usize,
        silhouette_weight: f64,
        mask_is_silhouette: bool,
        visible_silhouette: bool,
        prior_weight: f64,
        refine_top: usize,
        rendered_beyond_weight: f64,
    ) -> PyResult<Self> {
        let settings = settings(
            threads,
            mask_threshold,
            uv_tolerance,
            tta,
            refine,
            prior,
            locate_candidates,
            silhouette_weight,
            mask_is_silhouette,
            visible_silhouette,
            prior_weight,
            refine_top,
            rendered_beyond_weight,
        )?;
        let options = settings.options(session(py)?).map_err(to_py)?;
        let core = load(py, options, model, locator, map)?;
        Ok(Estimator {
            core,
            patient: None,
        })
    }

    /// Estimate the incus pose in `frame` ((H, W, 3) RGB, values 0–255: uint8, or any integer or
    /// float dtype, rounded) for the patient mesh (V, F) and camera matrix K (any numeric dtype).
    /// `mask` ((H, W): bool, True = incus; any numeric dtype of only 0 and 1, 1 = incus; other
    /// numeric values read as the CLI reads a mask PNG, > 127 = incus) or `bbox` (x, y, w, h)
    /// replace the locator, not both; an empty mask is a ValueError. A wrong shape or dtype is a
    /// ValueError / TypeError naming the argument.
    /// Returns the fields of `incusreg pose`'s JSON entry (docs/output.md: `found`, `cam_R_m2c`,
    /// `cam_t_m2c`, `cam_T_obj`, `inliers`, `correspondences`, `visible_pixels`,
    /// `reprojection_rmse_px`, `std_rot_deg`, `std_t_mm`, `std_centroid_mm`, `mirror_chosen`,
    /// `trusted` and `trust` (the trust decision and its reasons), `locator`, `hypothesis`,
    /// `timings_ms`, or `reason`), plus
    /// `image_points` / `object_points` (the 2D–3D correspondences, (n, 2) and (n, 3)) and
    /// `inlier_mask` (n,). `depth_mm`: with refinement, the measured distance of the ossicles from
    /// the camera (e.g. the microscope's focus distance), known to ±`depth_sigma` (a fraction);
    /// ValueError without refinement.
    #[pyo3(signature = (frame, V, F, K, mask=None, bbox=None, depth_mm=None, depth_sigma=0.1))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn estimate<'py>(
        &mut self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        V: &Bound<'py, PyAny>,
        F: &Bound<'py, PyAny>,
        K: &Bound<'py, PyAny>,
        mask: Option<&Bound<'py, PyAny>>,
        bbox: Option<Bound<'py, PyAny>>,
        depth_mm: Option<f64>,
        depth_sigma: f64,
    ) -> PyResult<Py<PyAny>> {
        let depth = depth_mm
            .map(|mm| DepthPrior::new(mm, depth_sigma, 1.0))
            .transpose()
            .map_err(to_py)?;
        self.core.set_depth(depth).map_err(to_py)?;
        let (w, h, pixels) = args::rgb_frame("frame", frame)?;
        let img = RgbImage::from_raw(w as u32, h as u32, pixels)
            .ok_or_else(|| PyValueError::new_err("frame size overflow"))?;
        // The frame camera's checks here, so that their messages name K.
        let k = Intrinsics::from_matrix(&args::matrix3("K", K)?, w as u32, h as u32)
            .and_then(|c| c.validate_frame().map(|()| c))
            .map_err(|e| PyValueError::new_err(format!("K: {e}")))?;
        let vertices = args::points3("V", V)?;
        let triangles = args::triangles("F", F)?;
        if mask.is_some() && bbox.is_some() {
            // The CLI's --mask and --bbox conflict too: one of them would be silently ignored.
            return Err(PyValueError::new_err(
                "give mask or bbox, not both (the mask's largest component gives the box)",
            ));
        }
        let user_mask = match mask {
            Some(m) => Some(Mask {
                width: w,
                height: h,
                data: args::mask("mask", m, h, w)?,
            }),
            None => None,
        };
        let bbox = bbox
            .map(|b| args::numbers::<4>("bbox", &b))
            .transpose()?
            .map(|[x, y, w, h]| BBox::new(x, y, w, h))
            .transpose()
            .map_err(to_py)?;
        let reuse = self
            .patient
            .as_ref()
            .is_some_and(|p| p.vertices == vertices && p.triangles == triangles);
        if !reuse {
            let mesh = Mesh::new(vertices, triangles)
                .map_err(|e| PyValueError::new_err(format!("mesh: {e}")))?;
            self.patient = Some(self.core.prepare(&mesh, "mesh").map_err(to_py)?);
        }
        let patient = self.patient.as_ref().expect("prepared above");
        let core = &mut self.core;
        let est = py
            .detach(|| {
                let hint = match (&user_mask, bbox) {
                    (Some(m), _) => Hint::Mask(m),
                    (None, Some(b)) => Hint::BBox(b),
                    (None, None) => Hint::Locate,
                };
                core.estimate(&img, patient, &k, hint)
            })
            .map_err(to_py)?;
        let out = json_to_py(py, &est.to_json())?;
        let d = out.bind(py);
        let c = &est.correspondences;
        let img_pts: Vec<Vec<f64>> = c.image.iter().map(|p| vec![p.x, p.y]).collect();
        let obj_pts: Vec<[f64; 3]> = c.object.iter().map(|p| [p.x, p.y, p.z]).collect();
        let img_arr = if img_pts.is_empty() {
            numpy::PyArray2::<f64>::zeros(py, [0, 2], false)
        } else {
            numpy::PyArray2::from_vec2(py, &img_pts).expect("rows of 2")
        };
        d.set_item("image_points", img_arr)?;
        d.set_item("object_points", convert::points3_array(py, &obj_pts))?;
        let inliers: Vec<bool> = match &est.outcome {
            Ok(r) => r.inliers.clone(),
            Err(_) => vec![false; c.image.len()],
        };
        d.set_item("inlier_mask", inliers.into_pyarray(py))?;
        Ok(out)
    }

    /// Run the coordinate-map network on a normalised (N, 3, S, S) batch (any numeric dtype, run as
    /// float32); returns
    /// (N, C, S, S): visibility, μ, ν, and the amodal silhouette when the model has one.
    fn run_coordmap<'py>(&mut self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let s = self.core.coordmap_meta().input_width;
        let a = args::f32_array(
            "x",
            x,
            &[Axis::Any("N"), Axis::Len(3), Axis::Len(s), Axis::Len(s)],
        )?;
        let n = a.shape()[0];
        // Else the network's non-finite output would be blamed on the model.
        if let Some(bad) = a.iter().find(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "x holds {bad}; expected finite values"
            )));
        }
        let data: Vec<f32> = a.iter().copied().collect();
        let core = &mut self.core;
        let channels = core.coordmap_meta().output_channels();
        let out = py.detach(|| core.run_coordmap(&data, n)).map_err(to_py)?;
        Ok(out
            .into_pyarray(py)
            .reshape([n, channels, s, s])?
            .into_any()
            .unbind())
    }

    /// The pipeline's settings as `incusreg pose` reports them (its JSON's `pipeline`).
    #[getter]
    fn pipeline(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &self.core.settings_json(false))
    }

    /// The coordinate-map model's `incusreg.*` metadata as a dict.
    #[getter]
    fn metadata(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &self.core.coordmap_meta().to_json())
    }
}

/// The identity hash of a coordinate map (docs/model_contract.md): FNV-1a 64 over north, south,
/// the sorted region and the triangles, as 16 lowercase hex digits.
#[pyfunction]
#[allow(non_snake_case)]
fn coordmap_id(F: &Bound<'_, PyAny>, north: u32, south: u32, region: Vec<i64>) -> PyResult<String> {
    let f = args::triangles("F", F)?;
    let region: Vec<u32> = region
        .iter()
        .map(|&v| {
            u32::try_from(v)
                .map_err(|_| PyValueError::new_err(format!("invalid region vertex {v}")))
        })
        .collect::<PyResult<_>>()?;
    Ok(incusreg_infer::coordmap_id(&f, north, south, &region))
}

/// Points (n, 3) and validity flags (n,).
type PointsAndFlags<'py> = (
    Bound<'py, numpy::PyArray2<f64>>,
    Bound<'py, numpy::PyArray1<bool>>,
);

/// The inverse of a per-vertex (μ, ν) map: each (μ, ν) located in the mapped triangle whose
/// (μ, ν) image contains it (snapped onto the nearest within `tolerance`), and its barycentric point
/// on the mesh `V`. The same index the pipeline uses (`incusreg_infer::UvInverter`). Returns the
/// points (n, 3) and a validity flag per query (False: outside the map's image).
#[pyfunction]
#[pyo3(signature = (V, F, lat, lon, north, south, mu, nu, tolerance=0.01))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn map_to_points<'py>(
    py: Python<'py>,
    V: &Bound<'py, PyAny>,
    F: &Bound<'py, PyAny>,
    lat: &Bound<'py, PyAny>,
    lon: &Bound<'py, PyAny>,
    north: u32,
    south: u32,
    mu: &Bound<'py, PyAny>,
    nu: &Bound<'py, PyAny>,
    tolerance: f64,
) -> PyResult<PointsAndFlags<'py>> {
    let v = args::points3("V", V)?;
    let f = args::triangles("F", F)?;
    let values = |name: &str, a: &Bound<'py, PyAny>| -> PyResult<Vec<f64>> {
        Ok(args::f64_array(name, a, &[Axis::Any("n")])?
            .iter()
            .copied()
            .collect())
    };
    let (lat, lon, mu, nu) = (
        values("lat", lat)?,
        values("lon", lon)?,
        values("mu", mu)?,
        values("nu", nu)?,
    );
    if lat.len() != v.len() || lon.len() != v.len() {
        return Err(PyValueError::new_err(format!(
            "lat and lon need one value per vertex ({}), got {} and {}",
            v.len(),
            lat.len(),
            lon.len()
        )));
    }
    if mu.len() != nu.len() {
        return Err(PyValueError::new_err("mu and nu must have the same length"));
    }
    let defined = |x: f64| x.is_finite().then_some(x);
    let map = AtlasMap::from_parts(
        "the map (lat, lon, north, south)",
        north,
        south,
        lat.iter().map(|&x| defined(x)).collect(),
        lon.iter().map(|&x| defined(x)).collect(),
    )
    .map_err(to_py)?;
    let (points, ok) = py
        .detach(|| -> Result<_, InferError> {
            let inverter = incusreg_infer::UvInverter::new(&map, &f, tolerance)?;
            let mut points = Vec::with_capacity(mu.len());
            let mut ok = Vec::with_capacity(mu.len());
            for (&m, &n) in mu.iter().zip(&nu) {
                match inverter.locate(m, n) {
                    Some(hit) => {
                        points.push(hit.point(&v));
                        ok.push(true);
                    }
                    None => {
                        points.push([f64::NAN; 3]);
                        ok.push(false);
                    }
                }
            }
            Ok((points, ok))
        })
        .map_err(to_py)?;
    Ok((convert::points3_array(py, &points), ok.into_pyarray(py)))
}

/// Which ear an ossicles mesh in atlas correspondence shows ("right" / "left"), from the sign of
/// the volume its shared triangle list encloses; None for a mesh enclosing no volume.
#[pyfunction]
#[allow(non_snake_case)]
fn mesh_side(V: &Bound<'_, PyAny>, F: &Bound<'_, PyAny>) -> PyResult<Option<&'static str>> {
    let v = args::points3("V", V)?;
    let f = args::triangles("F", F)?;
    if let Some(bad) = f.iter().flatten().find(|&&i| i as usize >= v.len()) {
        return Err(PyValueError::new_err(format!(
            "F refers to vertex {bad}, but V has {} vertices",
            v.len()
        )));
    }
    Ok(Side::of_atlas_mesh(&v, &f).map(|s| match s {
        Side::Right => "right",
        Side::Left => "left",
    }))
}

/// The viewing prior of training cases: the chordal mean of their camera-from-CT rotations in
/// the right-ear convention (left ears mirrored, `R → S R S`) and the RMS angle to it.
/// Returns `(mean (3, 3), spread_deg)`.
#[pyfunction]
fn viewing_prior<'py>(
    py: Python<'py>,
    rotations: Vec<Bound<'py, PyAny>>,
    sides: Vec<String>,
) -> PyResult<(Bound<'py, numpy::PyArray2<f64>>, f64)> {
    if rotations.len() != sides.len() {
        return Err(PyValueError::new_err(format!(
            "{} rotations but {} sides",
            rotations.len(),
            sides.len()
        )));
    }
    let mut rs = Vec::with_capacity(rotations.len());
    for (i, (r, side)) in rotations.into_iter().zip(&sides).enumerate() {
        let m = args::matrix3(&format!("rotations[{i}]"), &r)?;
        let rot = incusreg_pnp::nearest_rotation(&m)
            .ok_or_else(|| PyValueError::new_err(format!("rotations[{i}] is not finite")))?;
        if (rot.matrix() - m).amax() > 1e-4 {
            return Err(PyValueError::new_err(format!(
                "rotations[{i}] is not a rotation matrix"
            )));
        }
        let side = match side.as_str() {
            "right" => Side::Right,
            "left" => Side::Left,
            other => {
                return Err(PyValueError::new_err(format!(
                    "sides[{i}] is {other:?}, expected \"right\" or \"left\""
                )));
            }
        };
        rs.push((rot, side));
    }
    let prior = ViewingPrior::from_rotations(&rs)
        .ok_or_else(|| PyValueError::new_err("no rotations (or their mean is undefined)"))?;
    let m = prior.mean.matrix();
    let arr = numpy::ndarray::Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]);
    Ok((arr.into_pyarray(py), prior.spread_deg))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Estimator>()?;
    m.add_function(wrap_pyfunction!(mesh_side, m)?)?;
    m.add_function(wrap_pyfunction!(viewing_prior, m)?)?;
    m.add_function(wrap_pyfunction!(coordmap_id, m)?)?;
    m.add_function(wrap_pyfunction!(map_to_points, m)?)?;
    Ok(())
}
