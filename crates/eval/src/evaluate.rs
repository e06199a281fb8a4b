//! Running the pipeline on cases with ground truth and measuring every error the field reports.
//!
//! Per frame: the pose errors of the PnP crate's metrics (rotation; x, y, depth at the ossicles'
//! centroid; ADD, MSSD, MSPD), the coordinate-map errors of the network against the map rendered
//! at the true pose inside the same crop (mask IoU, mean |Δμ|, |Δν|), and the target errors: how
//! far the facial nerve and the chorda tympani placed by the estimate lie from where the truth puts
//! them (mean and max over their vertices) — the error a surgeon would see in the overlay.

use image::{GrayImage, RgbImage};
use incusreg_infer::score::DepthPrior;
use incusreg_infer::{
    AtlasFit, BBox, Crop, Estimator, FitOptions, FitTemplate, Hint, Mask, Patient, cache_dir_of,
    fnv1a64,
};
use incusreg_io::json;
use incusreg_pnp::{Pose, PoseErrors, metrics, pose_errors};
use nalgebra::Point3;
use serde_json::Value;

use crate::oracle::{Oracle, OracleProbe, TrueMap, TruthStart, map_attributes};
use crate::reviews::{random_camera_rotations, re_view};
use crate::{Case, EvalError, Summary};

/// How the incus is found in each evaluated frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HintKind {
    /// The locator network (the fully automatic pipeline).
    Locate,
    /// The case's hand-drawn mask (isolates the coordinate-map network and PnP).
    HandMask,
}

impl HintKind {
    /// The hints a user names (`eval --hint`), with what each does.
    pub const CHOICES: [(&'static str, &'static str); 2] = [
        (
            "locate",
            "The locator network finds the incus (the fully automatic pipeline).",
        ),
        (
            "hand-mask",
            "The case's hand_mask.png gives the incus region.",
        ),
    ];

    /// How reports name it.
    pub fn name(self) -> &'static str {
        match self {
            HintKind::Locate => "locate",
            HintKind::HandMask => "hand-mask",
        }
    }
}

impl std::str::FromStr for HintKind {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Self, EvalError> {
        match s {
            "locate" => Ok(HintKind::Locate),
            "hand-mask" => Ok(HintKind::HandMask),
            _ => Err(EvalError::Invalid(format!(
                "hint {s:?}: expected \"locate\" or \"hand-mask\""
            ))),
        }
    }
}

/// The most re-views per case (`eval --views`): each is one pose estimate (up to a few seconds
/// with refinement), so 1000 bound one case's evaluation to about an hour.
pub const MAX_VIEWS_PER_CASE: usize = 1000;

/// `views` when it is a number of re-views per case this evaluation takes, else the one-line
/// error with the range.
pub fn check_views(views: usize) -> Result<usize, EvalError> {
    if views <= MAX_VIEWS_PER_CASE {
        Ok(views)
    } else {
        Err(EvalError::Invalid(format!(
            "{views} re-views per case is outside [0, {MAX_VIEWS_PER_CASE}]"
        )))
    }
}

#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Synthetic re-views per case besides the real frame, at most [`MAX_VIEWS_PER_CASE`].
    pub views: usize,
    pub seed: u64,
    pub hint: HintKind,
    /// Largest camera roll of a re-view (degrees).
    pub max_roll_deg: f64,
    /// Give the refinement the case's facial nerve and chorda for the facial-recess cue.
    pub recess: bool,
    /// Simulate a measured depth (a microscope's focus distance) in every frame: the true depth of
    /// the mapped region's centroid times `1 + bias`, with this σ (`incusreg_infer::score::DepthPrior`).
    pub measured_depth: Option<MeasuredDepth>,
    /// Diagnostics: parts of the truth handed to the pose step (`crate::oracle`).
    pub oracle: Oracle,
    /// The pipeline sees this mesh of each case (a path relative to the case folder, e.g. a
    /// segmentation in its own topology) instead of its ossicles.obj, which stays the truth.
    pub patient_mesh: Option<std::path::PathBuf>,
    /// Fit a mesh that is not in atlas correspondence on the fly (cached beside it); refuse it
    /// otherwise.
    pub fit: bool,
    /// The template of that fit (an atlas-topology mesh) instead of the built-in one.
    pub fit_template: Option<incusreg_mesh::Mesh>,
}

/// How [`EvalOptions::measured_depth`] simulates the measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredDepth {
    pub sigma: f64,
    /// Relative error of the measurement (0.1: 10 % too far).
    pub bias: f64,
    pub weight: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            views: 0,
            seed: 0,
            hint: HintKind::Locate,
            max_roll_deg: 180.0,
            recess: false,
            measured_depth: None,
            oracle: Oracle::default(),
            patient_mesh: None,
            fit: true,
            fit_template: None,
        }
    }
}

/// Coordinate-map errors of one frame, over the crop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapErrors {
    /// Intersection over union of the predicted and the true visible incus.
    pub iou: f64,
    /// Mean |Δμ| and |Δν| over pixels visible in both.
    pub mean_abs_dmu: f64,
    pub mean_abs_dnu: f64,
    /// Least-squares slope of the predicted μ (ν) on the true one over the same pixels: 1 when
    /// the network keeps the map's spread, below 1 when it flattens it towards its mean (which
    /// PnP explains by a patch nearer the camera).
    pub mu_slope: f64,
    pub nu_slope: f64,
    pub true_pixels: usize,
    pub predicted_pixels: usize,
    /// With a model that predicts the amodal silhouette: its IoU with the mapped region rendered
    /// at the true pose, hidden by tissue or not.
    pub amodal_iou: Option<f64>,
}

/// How well the box the crop was built from (the locator's blob, or the hand mask's) matches
/// the visible incus: end to end, a crop off the incus is the error no later step can undo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxErrors {
    /// IoU of the box with the tight box of the hand mask's largest component (what
    /// `--hint hand-mask` uses: 1 there by construction).
    pub iou: f64,
    /// Distance between the two boxes' centres (frame pixels).
    pub centre_px: f64,
    /// The box's larger side over the true box's: the crop's zoom against the hand mask's.
    pub side_ratio: f64,
    /// Fraction of the hand mask's pixels inside the crop.
    pub incus_in_crop: f64,
}

/// Distances between an anatomy mesh placed by the estimate and by the truth (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetError {
    pub mean_mm: f64,
    pub max_mm: f64,
}

/// Everything measured on one frame.
#[derive(Debug, Clone)]
pub struct FrameReport {
    pub case: String,
    /// `"real"` or `"view N"`.
    pub frame: String,
    pub gt: Pose,
    pub estimate: Option<Pose>,
    /// Why there is no pose, when there is none.
    pub not_found: Option<String>,
    pub inliers: usize,
    pub correspondences: usize,
    pub rmse_px: Option<f64>,
    pub pose: Option<PoseErrors>,
    pub map: Option<MapErrors>,
    /// The crop's box against the hand mask (frames with a mask and a crop).
    pub incus_box: Option<BoxErrors>,
    pub facial_nerve: Option<TargetError>,
    pub chorda: Option<TargetError>,
    pub total_ms: f64,
    /// The render-and-compare selection's outcome, with refinement on.
    pub refinement: Option<incusreg_infer::Refinement>,
    /// What the region term did (`--refine region`).
    pub region: Option<incusreg_infer::RegionSummary>,
    /// The locator's blobs and the one chosen (with `--hint locate`).
    pub located: Option<incusreg_infer::Located>,
    /// With `--oracle truth-start`: where a refinement started at the truth ended.
    pub truth_start: Option<TruthStart>,
    /// Whether the pose may be shown as right (`incusreg_infer::trust`).
    pub trust: incusreg_infer::trust::Trust,
    /// How the mesh the pipeline saw was brought into atlas correspondence, when it was fitted
    /// on the fly (the case's ossicles.obj or [`EvalOptions::patient_mesh`]).
    pub fitted_mesh: Option<String>,
}

impl FrameReport {
    pub fn is_real(&self) -> bool {
        self.frame == "real"
    }
}

/// Evaluate one case: the real frame, then `options.views` exact re-views of it.
pub fn evaluate_case(
    case: &Case,
    estimator: &mut Estimator,
    options: &EvalOptions,
) -> Result<Vec<FrameReport>, EvalError> {
    check_views(options.views)?;
    let err = |message: String| EvalError::Case {
        case: case.name.clone(),
        message,
    };
    estimator
        .set_working_range(
            case.working_range_mm
                .unwrap_or(incusreg_infer::trust::DEFAULT_WORKING_RANGE_MM),
        )
        .map_err(|e| err(e.to_string()))?;
    let policy = match (options.fit, &options.fit_template) {
        (false, _) => AtlasFit::Refuse,
        (true, None) => AtlasFit::builtin(),
        (true, Some(mesh)) => AtlasFit::Fit {
            template: Box::new(
                FitTemplate::from_atlas_mesh(mesh.clone(), "the fit template")
                    .map_err(|e| err(e.to_string()))?,
            ),
            options: FitOptions::default(),
        },
    };
    let mut quiet = |_: &str| {};
    // The case's own ossicles.obj is the truth; with `patient_mesh` the pipeline sees another
    // mesh of the same patient (a segmentation in its own topology, fitted on the fly) and the
    // errors say what that costs.
    let truth_path = case.dir.join("ossicles.obj");
    let truth = if estimator.in_atlas_correspondence(&case.ossicles) {
        None
    } else {
        Some(
            estimator
                .prepare_fitted(
                    &case.ossicles,
                    &truth_path.display().to_string(),
                    &case.dir,
                    &policy,
                    &mut quiet,
                )
                .map_err(|e| err(e.to_string()))?,
        )
    };
    let prepared = match &options.patient_mesh {
        Some(name) => {
            let path = case.dir.join(name);
            let mesh = incusreg_mesh::read_mesh(&path).map_err(|e| err(e.to_string()))?;
            Some(
                estimator
                    .prepare_fitted(
                        &mesh,
                        &path.display().to_string(),
                        &cache_dir_of(&path),
                        &policy,
                        &mut quiet,
                    )
                    .map_err(|e| err(e.to_string()))?,
            )
        }
        None => None,
    };
    let notes: Vec<String> = [&truth, &prepared]
        .into_iter()
        .flatten()
        .filter_map(|p| p.note.clone())
        .collect();
    let fitted_mesh = (!notes.is_empty()).then(|| notes.join("; "));
    // The truth in atlas topology: what the oracle and the coordinate-map errors render.
    let truth_atlas = truth.as_ref().map_or(&case.ossicles, |t| &t.mesh);
    let patient = match (prepared, truth.as_ref()) {
        (Some(p), _) => p.patient,
        (None, Some(t)) => t.patient.clone(),
        (None, None) => estimator
            .prepare(&case.ossicles, &truth_path.display().to_string())
            .map_err(|e| err(e.to_string()))?,
    };
    let patient = match (options.recess, &case.facial_nerve, &case.chorda) {
        (false, ..) => patient,
        (true, Some(n), Some(c)) => patient.with_recess(n, c),
        (true, ..) => {
            return Err(err(
                "the recess cue needs facial_nerve.obj and chorda.obj in the case folder".into(),
            ));
        }
    };
    let needs_mask = options.hint == HintKind::HandMask || options.views > 0;
    let hand_mask = match (&case.hand_mask, needs_mask) {
        (Some(m), _) => Some(m.clone()),
        (None, false) => None,
        (None, true) => {
            return Err(err(format!(
                "{} is missing (needed by the hand-mask hint and by re-views)",
                case.dir.join("hand_mask.png").display()
            )));
        }
    };
    // Owned, so that the oracle can render the truth while the estimator runs.
    let map_uv = map_attributes(estimator.map());
    let mut reports = vec![evaluate_frame(
        case,
        truth_atlas,
        estimator,
        &patient,
        &map_uv,
        &case.frame,
        hand_mask.as_ref(),
        &case.gt,
        "real",
        options,
    )?];
    reports[0].fitted_mesh = fitted_mesh.clone();
    if options.views > 0 {
        let mask = hand_mask.as_ref().expect("checked above");
        let anchor = mask_centroid(mask).ok_or_else(|| err("the hand mask is empty".into()))?;
        let seed = options.seed ^ fnv1a64(case.name.as_bytes());
        for (i, r) in random_camera_rotations(
            &case.camera,
            &anchor,
            options.views,
            options.max_roll_deg,
            0.6,
            seed,
        )
        .iter()
        .enumerate()
        {
            let view = re_view(&case.frame, mask, &case.camera, &case.gt, r);
            let mut report = evaluate_frame(
                case,
                truth_atlas,
                estimator,
                &patient,
                &map_uv,
                &view.frame,
                Some(&view.mask),
                &view.pose,
                &format!("view {}", i + 1),
                options,
            )?;
            report.fitted_mesh = fitted_mesh.clone();
            reports.push(report);
        }
    }
    Ok(reports)
}

#[allow(clippy::too_many_arguments)]
fn evaluate_frame(
    case: &Case,
    truth_atlas: &incusreg_mesh::Mesh,
    estimator: &mut Estimator,
    patient: &Patient,
    map_uv: &[f64],
    frame: &RgbImage,
    mask: Option<&GrayImage>,
    gt: &Pose,
    label: &str,
    options: &EvalOptions,
) -> Result<FrameReport, EvalError> {
    let err = |message: String| EvalError::Case {
        case: case.name.clone(),
        message: format!("{label}: {message}"),
    };
    let user_mask = match (options.hint, mask) {
        (HintKind::HandMask, Some(m)) => Some(Mask::from_luma(m)),
        _ => None,
    };
    let hint = match &user_mask {
        Some(m) => Hint::Mask(m),
        None => Hint::Locate,
    };
    if let (Some(m), Some(scene), Some(select)) = (
        options.measured_depth,
        patient.scene.as_ref(),
        estimator.refine_options_mut(),
    ) {
        let z = (gt.rotation * scene.region_centroid() + gt.translation).z;
        select.score.depth = Some(
            DepthPrior::new(z * (1.0 + m.bias), m.sigma, m.weight)
                .map_err(|e| err(e.to_string()))?,
        );
    }
    let mut probe = OracleProbe {
        oracle: options.oracle,
        ossicles: truth_atlas,
        map_uv,
        camera: &case.camera,
        gt,
        mask,
        truth_start: None,
    };
    let est = estimator
        .estimate_probed(frame, patient, &case.camera, hint, &mut probe)
        .map_err(|e| err(e.to_string()))?;
    let truth_start = probe.truth_start;
    let vertices: Vec<Point3<f64>> = case
        .ossicles
        .vertices
        .iter()
        .map(|v| Point3::from(*v))
        .collect();
    let map_errors = match (&est.crop, mask) {
        (Some(crop), Some(m)) => Some(coordinate_map_errors(
            case,
            truth_atlas,
            map_uv,
            crop,
            m,
            gt,
            &est.network_output,
            estimator.options().mask_threshold,
        )?),
        _ => None,
    };
    let incus_box = match (est.bbox, &est.crop, mask) {
        (Some(b), Some(crop), Some(m)) => box_errors(&b, crop, m),
        _ => None,
    };
    let mut report = FrameReport {
        case: case.name.clone(),
        frame: label.to_string(),
        gt: *gt,
        estimate: None,
        not_found: None,
        inliers: 0,
        correspondences: est.correspondences.image.len(),
        rmse_px: None,
        pose: None,
        map: map_errors,
        incus_box,
        facial_nerve: None,
        chorda: None,
        total_ms: est.timings.total,
        refinement: est.refinement.clone(),
        region: est.region,
        located: est.located,
        truth_start,
        trust: est.trust.clone(),
        fitted_mesh: None,
    };
    match &est.outcome {
        Ok(r) => {
            report.estimate = Some(r.pose);
            report.inliers = r.inlier_count;
            report.rmse_px = Some(r.rmse_px);
            // MSPD is undefined when the estimate puts part of the mesh behind the camera; the
            // other errors still are.
            report.pose = Some(
                pose_errors(&r.pose, gt, Some(&vertices), Some(&case.camera))
                    .or_else(|_| pose_errors(&r.pose, gt, Some(&vertices), None))
                    .map_err(|e| err(e.to_string()))?,
            );
            let target = |mesh: &Option<incusreg_mesh::Mesh>| {
                mesh.as_ref().map(|m| {
                    let pts: Vec<Point3<f64>> =
                        m.vertices.iter().map(|v| Point3::from(*v)).collect();
                    TargetError {
                        mean_mm: metrics::add(&r.pose, gt, &pts),
                        max_mm: metrics::mssd(&r.pose, gt, &pts),
                    }
                })
            };
            report.facial_nerve = target(&case.facial_nerve);
            report.chorda = target(&case.chorda);
        }
        Err(nf) => report.not_found = Some(nf.reason.clone()),
    }
    Ok(report)
}

/// [`BoxErrors`] of the box `b` (and the crop built from it) against the hand mask `mask`;
/// `None` when the mask is empty.
fn box_errors(b: &BBox, crop: &Crop, mask: &GrayImage) -> Option<BoxErrors> {
    let (w, h) = mask.dimensions();
    let mask = Mask::from_luma(mask);
    let (t, _) = mask.bbox_in_frame(w, h)?;
    let ix = (b.x + b.w).min(t.x + t.w) - b.x.max(t.x);
    let iy = (b.y + b.h).min(t.y + t.h) - b.y.max(t.y);
    let inter = ix.max(0.0) * iy.max(0.0);
    let centre = |b: &BBox| (b.x + b.w / 2.0, b.y + b.h / 2.0);
    let ((bx, by), (tx, ty)) = (centre(b), centre(&t));
    let (mut inside, mut total) = (0usize, 0usize);
    for (p, _) in mask.data.iter().enumerate().filter(|(_, set)| **set) {
        total += 1;
        let (cx, cy) = ((p % mask.width) as f64 + 0.5, (p / mask.width) as f64 + 0.5);
        inside += usize::from(
            cx >= crop.x0 && cx < crop.x0 + crop.side && cy >= crop.y0 && cy < crop.y0 + crop.side,
        );
    }
    Some(BoxErrors {
        iou: inter / (b.w * b.h + t.w * t.h - inter),
        centre_px: (bx - tx).hypot(by - ty),
        side_ratio: b.w.max(b.h) / t.w.max(t.h),
        incus_in_crop: inside as f64 / total.max(1) as f64,
    })
}

/// The network's (mask, μ, ν) against the truth in the same crop: the map rendered at the true
/// pose (the whole ossicles occlude, only the mapped region counts) ∩ the hand mask.
#[allow(clippy::too_many_arguments)]
fn coordinate_map_errors(
    case: &Case,
    truth_atlas: &incusreg_mesh::Mesh,
    map_uv: &[f64],
    crop: &Crop,
    mask: &GrayImage,
    gt: &Pose,
    output: &[f32],
    threshold: f32,
) -> Result<MapErrors, EvalError> {
    let truth_map = TrueMap::render(truth_atlas, map_uv, &case.camera, crop, gt, Some(mask))
        .map_err(|message| EvalError::Case {
            case: case.name.clone(),
            message,
        })?;
    let plane = crop.size * crop.size;
    let (mut inter, mut union, mut truth, mut predicted) = (0usize, 0usize, 0usize, 0usize);
    let (mut dmu, mut dnu) = (0.0, 0.0);
    let amodal = (output.len() == 4 * plane).then(|| &output[3 * plane..]);
    let (mut amodal_inter, mut amodal_union) = (0usize, 0usize);
    let mut mu_fit = SlopeFit::default();
    let mut nu_fit = SlopeFit::default();
    for p in 0..plane {
        let mapped = truth_map.uv[p].is_some();
        let true_uv = truth_map.uv[p]
            .filter(|_| truth_map.in_mask[p])
            .map(|[mu, nu]| (mu, nu));
        if let Some(am) = amodal {
            let pred = am[p] > threshold;
            amodal_inter += (pred && mapped) as usize;
            amodal_union += (pred || mapped) as usize;
        }
        let pred = output[p] > threshold;
        truth += true_uv.is_some() as usize;
        predicted += pred as usize;
        if let (Some((mu, nu)), true) = (true_uv, pred) {
            inter += 1;
            dmu += (output[plane + p] as f64 - mu).abs();
            dnu += (output[2 * plane + p] as f64 - nu).abs();
            mu_fit.add(mu, output[plane + p] as f64);
            nu_fit.add(nu, output[2 * plane + p] as f64);
        }
        union += (true_uv.is_some() || pred) as usize;
    }
    Ok(MapErrors {
        iou: if union > 0 {
            inter as f64 / union as f64
        } else {
            0.0
        },
        mean_abs_dmu: if inter > 0 {
            dmu / inter as f64
        } else {
            f64::NAN
        },
        mean_abs_dnu: if inter > 0 {
            dnu / inter as f64
        } else {
            f64::NAN
        },
        mu_slope: mu_fit.slope(),
        nu_slope: nu_fit.slope(),
        true_pixels: truth,
        predicted_pixels: predicted,
        amodal_iou: amodal.map(|_| {
            if amodal_union > 0 {
                amodal_inter as f64 / amodal_union as f64
            } else {
                0.0
            }
        }),
    })
}

/// Running sums for the least-squares slope of y on x.
#[derive(Default)]
struct SlopeFit {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
}

impl SlopeFit {
    fn add(&mut self, x: f64, y: f64) {
        self.n += 1.0;
        self.sx += x;
        self.sy += y;
        self.sxx += x * x;
        self.sxy += x * y;
    }

    /// NaN with fewer than two distinct x.
    fn slope(&self) -> f64 {
        let var = self.sxx - self.sx * self.sx / self.n;
        let cov = self.sxy - self.sx * self.sy / self.n;
        if self.n >= 2.0 && var > 1e-12 * self.n {
            cov / var
        } else {
            f64::NAN
        }
    }
}

fn mask_centroid(mask: &GrayImage) -> Option<nalgebra::Point2<f64>> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for (x, y, p) in mask.enumerate_pixels() {
        if p.0[0] > incusreg_infer::MASK_INSIDE_ABOVE {
            sx += x as f64 + 0.5;
            sy += y as f64 + 0.5;
            n += 1;
        }
    }
    (n > 0).then(|| nalgebra::Point2::new(sx / n as f64, sy / n as f64))
}

/// JSON of one frame's report. `null` is a figure the frame does not have (no pose, no mask)
/// or one that is undefined on it (|Δμ| with no pixel in both masks, a slope with no spread of the
/// true μ: docs/output.md); every other figure is written as computed, so a non-finite one is
/// refused by the writer (`incusreg_io::to_string_pretty`) rather than hidden as `null`.
pub fn frame_json(r: &FrameReport) -> Value {
    let num = |x: f64| json!(x);
    let undefined_as_null = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    let pose = r.pose.map(|e| e.to_json());
    let target = |t: Option<TargetError>| {
        t.map(|t| json!({"mean_mm": num(t.mean_mm), "max_mm": num(t.max_mm)}))
    };
    json!({
        "case": r.case,
        "frame": r.frame,
        "fitted_mesh": r.fitted_mesh,
        "found": r.estimate.is_some(),
        "not_found_reason": r.not_found,
        "cam_T_obj": r.estimate.map(|p| p.homogeneous_rows()),
        "gt_cam_T_obj": r.gt.homogeneous_rows(),
        "inliers": r.inliers,
        "correspondences": r.correspondences,
        "reprojection_rmse_px": r.rmse_px.map(num),
        "pose_errors": pose,
        "coordinate_map": r.map.map(|m| json!({
            "mask_iou": num(m.iou),
            "mean_abs_dmu": undefined_as_null(m.mean_abs_dmu),
            "mean_abs_dnu": undefined_as_null(m.mean_abs_dnu),
            "mu_slope": undefined_as_null(m.mu_slope),
            "nu_slope": undefined_as_null(m.nu_slope),
            "true_pixels": m.true_pixels,
            "predicted_pixels": m.predicted_pixels,
            "amodal_iou": m.amodal_iou.map(num),
        })),
        "incus_box": r.incus_box.map(|b| json!({
            "iou": num(b.iou),
            "centre_px": num(b.centre_px),
            "side_ratio": num(b.side_ratio),
            "incus_in_crop": num(b.incus_in_crop),
        })),
        "targets": {"facial_nerve": target(r.facial_nerve), "chorda": target(r.chorda)},
        "total_ms": num(r.total_ms),
        "hypothesis": r.refinement.as_ref().map(|f| f.to_json()),
        "region_term": r.region.as_ref().map(|g| g.to_json()),
        "locator": r.located.map(|l| l.to_json()),
        "trusted": r.trust.trusted,
        "trust": r.trust.to_json(),
        "truth_start": r.truth_start.map(|t| json!({
            "rotation_deg": num(t.rotation_deg),
            "cost": num(t.cost),
            "winner_cost": num(t.winner_cost),
        })),
    })
}

/// The quantities summarised over a set of frames. The pose errors' summaries are of their
/// absolute values (`abs_dx_mm` = |dx_mm|, ...; [`PoseErrors::to_json`] keeps the signs).
pub const SUMMARY_COLUMNS: [&str; 17] = [
    "rotation_deg",
    "abs_dx_mm",
    "abs_dy_mm",
    "abs_dz_percent",
    "add_mm",
    "mask_iou",
    "amodal_iou",
    "mean_abs_dmu",
    "mean_abs_dnu",
    "mu_slope",
    "nu_slope",
    "facial_nerve_mean_mm",
    "truth_start_deg",
    "box_iou",
    "box_centre_px",
    "incus_in_crop",
    "locator_probability",
];

/// One value per frame of a summary column (`None` where the frame lacks it).
pub fn column(r: &FrameReport, name: &str) -> Option<f64> {
    let pose = r.pose.as_ref();
    match name {
        "rotation_deg" => pose.map(|e| e.rotation_deg),
        "abs_dx_mm" => pose.map(|e| e.translation_mm[0].abs()),
        "abs_dy_mm" => pose.map(|e| e.translation_mm[1].abs()),
        "abs_dz_percent" => pose.map(|e| e.depth_error_pct.abs()),
        "add_mm" => pose.and_then(|e| e.add_mm),
        "mask_iou" => r.map.map(|m| m.iou),
        "amodal_iou" => r.map.and_then(|m| m.amodal_iou),
        "mean_abs_dmu" => r.map.map(|m| m.mean_abs_dmu),
        "mean_abs_dnu" => r.map.map(|m| m.mean_abs_dnu),
        "mu_slope" => r.map.map(|m| m.mu_slope),
        "nu_slope" => r.map.map(|m| m.nu_slope),
        "facial_nerve_mean_mm" => r.facial_nerve.map(|t| t.mean_mm),
        "truth_start_deg" => r.truth_start.map(|t| t.rotation_deg),
        "box_iou" => r.incus_box.map(|b| b.iou),
        "box_centre_px" => r.incus_box.map(|b| b.centre_px),
        "incus_in_crop" => r.incus_box.map(|b| b.incus_in_crop),
        "locator_probability" => r.located.map(|l| l.mean_probability as f64),
        _ => None,
    }
}

/// Mean / median / max of every summary column over `frames`, plus how many had a pose.
pub fn summarise(frames: &[&FrameReport]) -> Value {
    let mut out = serde_json::Map::new();
    out.insert("frames".into(), json!(frames.len()));
    out.insert(
        "found".into(),
        json!(frames.iter().filter(|f| f.estimate.is_some()).count()),
    );
    for name in SUMMARY_COLUMNS {
        let v: Vec<f64> = frames.iter().filter_map(|f| column(f, name)).collect();
        out.insert(
            name.into(),
            Summary::of(&v).map_or(
                Value::Null,
                |s| json!({"mean": s.mean, "median": s.median, "max": s.max, "count": s.count}),
            ),
        );
    }
    Value::Object(out)
}

#[cfg(test)]
mod tests {
    use super::{SlopeFit, box_errors};
    use image::{GrayImage, Luma};
    use incusreg_infer::{BBox, Crop};

    #[test]
    fn a_box_half_off_the_incus_is_measured_against_the_hand_mask() {
        // The hand mask: a 20 × 20 square at (20, 10), and a stray pixel (a smaller component)
        // outside any crop below, which counts as incus missed but not in the true box.
        let mut mask = GrayImage::new(100, 80);
        for y in 10..30 {
            for x in 20..40 {
                mask.put_pixel(x, y, Luma([255]));
            }
        }
        mask.put_pixel(95, 75, Luma([255]));
        let b = BBox::new(30.0, 10.0, 20.0, 20.0).unwrap();
        // Side 30 centred on (40, 20): columns 25..55 hold 15 of the square's 20.
        let crop = Crop::from_bbox(&b, 1.5, 64);
        let e = box_errors(&b, &crop, &mask).unwrap();
        assert!((e.iou - 1.0 / 3.0).abs() < 1e-12, "{e:?}");
        assert!((e.centre_px - 10.0).abs() < 1e-12);
        assert!((e.side_ratio - 1.0).abs() < 1e-12);
        assert!((e.incus_in_crop - 300.0 / 401.0).abs() < 1e-12);
        // The hand mask's own box: exact.
        let t = BBox::new(20.0, 10.0, 20.0, 20.0).unwrap();
        let e = box_errors(&t, &Crop::from_bbox(&t, 1.5, 64), &mask).unwrap();
        assert_eq!((e.iou, e.centre_px, e.side_ratio), (1.0, 0.0, 1.0));
        assert!(box_errors(&t, &crop, &GrayImage::new(100, 80)).is_none());
    }

    #[test]
    fn slope_of_a_flattened_map_is_its_factor() {
        let mut f = SlopeFit::default();
        for i in 0..50 {
            let x = 0.2 + 0.01 * i as f64;
            // Flattened by 0.6 towards 0.45, with noise that averages out.
            let noise = if i % 2 == 0 { 0.003 } else { -0.003 };
            f.add(x, 0.45 + 0.6 * (x - 0.45) + noise);
        }
        assert!((f.slope() - 0.6).abs() < 0.01, "{}", f.slope());
        let mut g = SlopeFit::default();
        g.add(0.3, 0.1);
        g.add(0.3, 0.5);
        assert!(g.slope().is_nan());
    }
}
