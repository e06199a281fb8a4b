//! Bindings of incusreg-track: `Tracker` (a video, one frame per `update`).

use std::path::PathBuf;

use incusreg_infer::{BBox, Estimator as CoreEstimator, Mask, Patient, RgbImage};
use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_track::{Start, Tracker as CoreTracker, TrackerOptions};
use nalgebra::Matrix3;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::args;
use crate::infer::{json_to_py, load, session, settings, to_py};

/// Follows the incus through a video, one frame per `update`, with the decisions of
/// `incusreg track`: acquire on the first frame (and after a loss) with the pipeline in its
/// accuracy mode, then predict, crop around the predicted incus, one network run, seeded PnP,
/// the region term (or, without it, the fast refinement) and the filter per frame; lost
/// when the frame's figures or its jump from the prediction say so.
///
/// `V`, `F`: the patient's ossicles mesh in atlas correspondence ((n, 3) and (m, 3), any
/// numeric dtype; `incusreg.fit_atlas` brings another segmentation into it); `K`: the camera
/// matrix (3, 3) of the frames, whose size is the first frame's. The start, at most one of:
/// `bbox` (x, y, w, h: the incus box in the first frame), `mask` ((H, W): the visible incus in
/// the first frame, read as `Estimator.estimate` reads its mask: bool, 0/1, or grey > 127),
/// `init_pose` ((4, 4) camera-from-CT, mm: the first frame is followed from it); none: the
/// locator. Without a locator (none built in, none given) a loss is re-acquired from the box or
/// mask. `track_refine=True` is `incusreg track --track-refine` (tracked frames get the fast
/// render-and-compare refinement), `False` `--no-track-refine`, `None` the command's default
/// (only with `region_term=False`), `region_term=False` is `--no-region-term` (no SRT3D
/// colour-statistics term). The other
/// keywords are the `Estimator`'s but `tta` and `refine`, which the tracker chooses per frame
/// (acquisition with both, `refine="thorough"`); they are the options of `incusreg track` with
/// underscores for dashes, the same defaults; `threads=None` is one ONNX Runtime thread with the region term,
/// which runs beside the network on the other core, else one per core). ValueError for bad
/// input, RuntimeError for a failure at run time.
/// The tracker keeps the filter's state and one box, never a frame.
#[pyclass(module = "incusreg._incusreg")]
struct Tracker {
    core: CoreTracker,
    estimator: CoreEstimator,
    patient: Patient,
    k: Matrix3<f64>,
    /// `K` at the size of the sequence's first frame.
    camera: Option<Intrinsics>,
    /// Frames taken since the start or `reset()`: the next frame's index.
    frames: usize,
}

#[pymethods]
impl Tracker {
    #[new]
    #[pyo3(signature = (V, F, K, bbox=None, mask=None, init_pose=None, model=None, locator=None, map=None, threads=None, mask_threshold=0.5, uv_tolerance=0.01, prior="model", locate_candidates=3, silhouette_weight=1.0, mask_is_silhouette=false, visible_silhouette=false, prior_weight=0.05, refine_top=1, rendered_beyond_weight=1.0, track_refine=None, region_term=true))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new<'py>(
        py: Python<'py>,
        V: &Bound<'py, PyAny>,
        F: &Bound<'py, PyAny>,
        K: &Bound<'py, PyAny>,
        bbox: Option<Bound<'py, PyAny>>,
        mask: Option<&Bound<'py, PyAny>>,
        init_pose: Option<&Bound<'py, PyAny>>,
        model: Option<PathBuf>,
        locator: Option<PathBuf>,
        map: Option<PathBuf>,
        threads: Option<usize>,
        mask_threshold: f32,
        uv_tolerance: f64,
        prior: &str,
        locate_candidates: usize,
        silhouette_weight: f64,
        mask_is_silhouette: bool,
        visible_silhouette: bool,
        prior_weight: f64,
        refine_top: usize,
        rendered_beyond_weight: f64,
        track_refine: Option<bool>,
        region_term: bool,
    ) -> PyResult<Self> {
        let vertices = args::points3("V", V)?;
        let triangles = args::triangles("F", F)?;
        let k = args::matrix3("K", K)?;
        // The form of K now; its size is the first frame's.
        Intrinsics::from_matrix(&k, 1, 1)
            .and_then(|c| c.validate_focal_lengths())
            .map_err(|e| PyValueError::new_err(format!("K: {e}")))?;
        let bbox = bbox
            .map(|b| args::numbers::<4>("bbox", &b))
            .transpose()?
            .map(|[x, y, w, h]| BBox::new(x, y, w, h))
            .transpose()
            .map_err(to_py)?;
        let mask = match mask {
            Some(m) => {
                let (width, height, data) = args::mask_any_size("mask", m)?;
                Some(Mask {
                    width,
                    height,
                    data,
                })
            }
            None => None,
        };
        let init_pose = match init_pose {
            Some(p) => Some(
                Pose::from_homogeneous(&args::matrix4("init_pose", p)?)
                    .map_err(|e| PyValueError::new_err(format!("init_pose: {e}")))?,
            ),
            None => None,
        };
        let settings = settings(
            incusreg_track::network_threads(threads, region_term),
            mask_threshold,
            uv_tolerance,
            // The tracker chooses both per frame.
            false,
            "off",
            prior,
            locate_candidates,
            silhouette_weight,
            mask_is_silhouette,
            visible_silhouette,
            prior_weight,
            refine_top,
            rendered_beyond_weight,
        )?;
        let options =
            TrackerOptions::from_settings(&settings, session(py)?, track_refine, region_term)
                .map_err(to_py)?;
        let start = Start::from_choices(bbox, mask, init_pose).map_err(to_py)?;
        let mut estimator = load(py, options.acquire.clone(), model, locator, map)?;
        let mesh = Mesh::new(vertices, triangles)
            .map_err(|e| PyValueError::new_err(format!("mesh: {e}")))?;
        let patient = estimator.prepare(&mesh, "mesh").map_err(to_py)?;
        start
            .check(&patient.vertices)
            .map_err(|e| PyValueError::new_err(format!("init_pose: {e}")))?;
        let core = py
            .detach(|| CoreTracker::with_estimator(start, options, &mut estimator))
            .map_err(to_py)?;
        Ok(Tracker {
            core,
            estimator,
            patient,
            k,
            camera: None,
            frames: 0,
        })
    }

    /// The next frame ((H, W, 3) RGB, values 0–255: uint8, or any integer or float dtype,
    /// rounded; every frame the size of the first), and `timestamp_s`, its time in the video if
    /// known. Returns `incusreg track`'s entry of the frame (docs/video.md): the pose entry of
    /// `incusreg pose` (`found`, `cam_R_m2c`, `cam_t_m2c`, `cam_T_obj`, `inliers`,
    /// `correspondences`, `visible_pixels`, `reprojection_rmse_px`, `std_rot_deg`, `std_t_mm`,
    /// `std_centroid_mm`, `mirror_chosen`, `trusted`, `trust`, `bbox`, `locator`, `hypothesis`,
    /// `timings_ms`, or `reason`) with the pose keys holding the filtered pose and `trusted` /
    /// `trust` decided at it (never trusted when lost: draw the anatomy only where `trusted` is
    /// True, as `incusreg track --overlay-dir` does), plus `tracking`
    /// ("acquired", "tracked", "reacquired" or "lost"), `bbox_from` ("track", "bbox", "mask",
    /// "locator"), the pipeline's own pose of the frame as `raw_cam_R_m2c`, `raw_cam_t_m2c`,
    /// `raw_cam_T_obj`, `track_std_rot_deg`, `innovation_sigmas`, `innovation_deg`,
    /// `lost_reason`, `frame` (the frame's index since the start or `reset()`) and
    /// `timestamp_s`. A lost frame is `found` False with only the `raw_` pose keys. ValueError
    /// for a bad frame (shape, dtype, values, a size other than the first frame's); after a
    /// RuntimeError the track is let go (the next frame is acquired anew).
    #[pyo3(signature = (frame, timestamp_s=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
        timestamp_s: Option<f64>,
    ) -> PyResult<Py<PyAny>> {
        let (w, h, pixels) = args::rgb_frame("frame", frame)?;
        let img = RgbImage::from_raw(w as u32, h as u32, pixels)
            .ok_or_else(|| PyValueError::new_err("frame size overflow"))?;
        let k = match self.camera {
            Some(k) if (k.width as usize, k.height as usize) != (w, h) => {
                return Err(PyValueError::new_err(format!(
                    "frame is {w}×{h} pixels but the sequence's first frame was {}×{} (reset() starts a new sequence)",
                    k.width, k.height
                )));
            }
            Some(k) => k,
            None => Intrinsics::from_matrix(&self.k, w as u32, h as u32)
                .and_then(|c| c.validate_frame().map(|()| c))
                .map_err(|e| PyValueError::new_err(format!("K: {e}")))?,
        };
        let (core, estimator, patient) = (&mut self.core, &mut self.estimator, &self.patient);
        let tracked = py
            .detach(|| core.update(estimator, &img, patient, &k))
            .map_err(to_py)?;
        self.camera = Some(k);
        let entry = tracked.entry(self.frames, timestamp_s);
        self.frames += 1;
        json_to_py(py, &entry)
    }

    /// Start a new sequence: the next frame is acquired from the start as the first one (index
    /// 0, any size).
    fn reset(&mut self) {
        self.core.reset();
        self.camera = None;
        self.frames = 0;
    }

    /// Whether a track holds (the next frame is followed from the last pose, not acquired).
    #[getter]
    fn holds(&self) -> bool {
        self.core.holds()
    }

    /// Frames taken since the start or `reset()` (the next frame's `frame` index).
    #[getter]
    fn frames(&self) -> usize {
        self.frames
    }

    /// The pipeline's settings as `incusreg track` reports them (its JSON's `pipeline`).
    #[getter]
    fn pipeline(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &self.estimator.settings_json(false))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Tracker>()?;
    Ok(())
}
