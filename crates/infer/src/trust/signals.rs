//! What a frame's estimate says about its own quality: the measured signals the physical checks
//! and the calibration read.

use incusreg_pnp::{Intrinsics, PnpResult, Pose};
use serde::Serialize;

use crate::pipeline::{Located, Refinement};
use crate::prior::ViewingPrior;
use crate::score::{MappedScene, Observation, ScoreOptions, Scorer};
use crate::{Crop, InferError};

/// The calibration's features, by name (docs/model_contract.md, `incusreg.trust`).
pub const FEATURES: [&str; 11] = [
    "mask_iou",
    "abs_log_size_ratio",
    "inlier_ratio",
    "rmse_px",
    "log_std_rot_deg",
    "log_std_centroid_mm",
    "margin",
    "locator_mean_probability",
    "locator_unsure",
    "prior_sigmas",
    "log_visible_pixels",
];

/// A margin without a distinct runner-up is infinite; beyond this the hypotheses are told apart
/// anyway, so the feature saturates here.
const MARGIN_CAP: f64 = 0.5;

/// The signals of one frame with a pose (null in the JSON where not measured).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Signals {
    /// Camera-frame depth (mm) of the ossicles' centroid (the mesh's vertex mean) at the pose.
    pub depth_mm: f64,
    /// Soft IoU of the incus (the mapped region) rendered at the pose with the network's visible
    /// silhouette (the visible one for every model, so that a calibration fit on models without an
    /// amodal plane applies to one with it).
    pub mask_iou: Option<f64>,
    /// √(rendered incus pixels / silhouette pixels): the rendered incus's linear size against the
    /// network's amodal silhouette when it gives one, else its visible silhouette (1: the same size).
    pub size_ratio: Option<f64>,
    /// The same against the visible silhouette, for every model (the calibration's feature).
    pub visible_size_ratio: Option<f64>,
    /// `size_ratio` is against the amodal silhouette (the whole incus, hidden by tissue or not);
    /// otherwise against the visible part, which tissue may make smaller than the render.
    pub amodal_silhouette: bool,
    pub inlier_ratio: f64,
    pub rmse_px: f64,
    pub std_rot_deg: f64,
    /// Norm of the σ of the ossicles' centroid (mm).
    pub std_centroid_mm: f64,
    /// The render-and-compare runner-up's cost minus the winner's, when refinement ran.
    pub margin: Option<f64>,
    pub locator_mean_probability: Option<f64>,
    pub locator_unsure: Option<bool>,
    /// Angle (degrees) of the optical axis to the viewing prior's mean direction, and the prior's
    /// σ (degrees), when the model has a prior.
    pub prior_deg: Option<f64>,
    pub prior_spread_deg: Option<f64>,
    /// Crop pixels the network sees as incus.
    pub visible_pixels: usize,
}

impl Signals {
    /// One calibration feature by name (see [`FEATURES`]); `None` where not measured.
    pub fn feature(&self, name: &str) -> Option<f64> {
        let ln = |x: f64| (x > 0.0).then(|| x.ln());
        match name {
            "mask_iou" => self.mask_iou,
            "abs_log_size_ratio" => self.visible_size_ratio.and_then(ln).map(f64::abs),
            "inlier_ratio" => Some(self.inlier_ratio),
            "rmse_px" => Some(self.rmse_px),
            "log_std_rot_deg" => ln(self.std_rot_deg.max(1e-3)),
            "log_std_centroid_mm" => ln(self.std_centroid_mm.max(1e-3)),
            "margin" => self.margin.map(|m| m.min(MARGIN_CAP)),
            "locator_mean_probability" => self.locator_mean_probability,
            "locator_unsure" => self.locator_unsure.map(|u| if u { 1.0 } else { 0.0 }),
            "prior_sigmas" => match (self.prior_deg, self.prior_spread_deg) {
                (Some(d), Some(s)) if s > 0.0 => Some(d / s),
                _ => None,
            },
            "log_visible_pixels" => ln(self.visible_pixels.max(1) as f64),
            _ => None,
        }
        .filter(|x| x.is_finite())
    }

    /// Every feature by name, null where not measured (the `features` of the trust JSON, which
    /// the calibration is fit on).
    pub fn features_json(&self) -> serde_json::Value {
        FEATURES
            .iter()
            .map(|&n| (n.to_string(), serde_json::json!(self.feature(n))))
            .collect::<serde_json::Map<_, _>>()
            .into()
    }
}

/// What the signals are measured from.
pub struct SignalInputs<'a> {
    pub result: &'a PnpResult,
    pub refinement: Option<&'a Refinement>,
    pub located: Option<&'a Located>,
    /// The patient's ossicles (CT frame, mm).
    pub vertices: &'a [[f64; 3]],
    /// The patient's mapped scene (renders the incus).
    pub scene: Option<&'a MappedScene>,
    pub network_output: &'a [f32],
    pub crop: &'a Crop,
    pub allowed: Option<&'a [bool]>,
    pub camera: &'a Intrinsics,
    pub prior: Option<&'a ViewingPrior>,
    pub threshold: f32,
    /// Compare the render with the amodal silhouette (when the network gives one).
    pub amodal: bool,
    pub visible_pixels: usize,
}

/// The camera-frame depth (mm) of the vertices' mean at `pose`.
pub fn centroid_depth(pose: &Pose, vertices: &[[f64; 3]]) -> f64 {
    let n = vertices.len().max(1) as f64;
    let c = vertices.iter().fold(nalgebra::Vector3::zeros(), |a, v| {
        a + nalgebra::Vector3::new(v[0], v[1], v[2])
    }) / n;
    (pose.rotation * c + pose.translation).z
}

/// Measure the signals of a frame's pose.
pub fn measure(i: &SignalInputs<'_>) -> Result<Signals, InferError> {
    let pose = &i.result.pose;
    let agreement = match i.scene {
        Some(scene) => Some(silhouette_agreement(i, scene, pose)?),
        None => None,
    };
    let side = i.scene.and_then(|s| s.side());
    let prior_deg = i
        .prior
        .map(|p| p.direction_and_roll_deg(&pose.rotation, side).0);
    let s = i.result.std_centroid_mm;
    Ok(Signals {
        depth_mm: centroid_depth(pose, i.vertices),
        mask_iou: agreement.map(|a| a.mask_iou),
        size_ratio: agreement.and_then(|a| a.amodal_size_ratio.or(a.visible_size_ratio)),
        visible_size_ratio: agreement.and_then(|a| a.visible_size_ratio),
        amodal_silhouette: agreement.is_some_and(|a| a.amodal_size_ratio.is_some()),
        inlier_ratio: i.result.inlier_ratio,
        rmse_px: i.result.rmse_px,
        std_rot_deg: i.result.std_rot_deg,
        std_centroid_mm: (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt(),
        margin: i.refinement.map(|r| r.margin).filter(|m| !m.is_nan()),
        locator_mean_probability: i.located.map(|l| l.mean_probability as f64),
        locator_unsure: i.located.map(|l| l.unsure()),
        prior_deg,
        prior_spread_deg: i.prior.map(|p| p.spread_deg),
        visible_pixels: i.visible_pixels,
    })
}

#[derive(Debug, Clone, Copy)]
struct Agreement {
    mask_iou: f64,
    visible_size_ratio: Option<f64>,
    amodal_size_ratio: Option<f64>,
}

/// The visible silhouette's IoU with the incus rendered at `pose` in the crop, and the render's
/// size against the visible and (when the network gives it) the amodal silhouette.
fn silhouette_agreement(
    i: &SignalInputs<'_>,
    scene: &MappedScene,
    pose: &Pose,
) -> Result<Agreement, InferError> {
    let obs =
        Observation::from_network_output(i.network_output, i.crop.size, i.threshold, i.allowed)?;
    let options = ScoreOptions {
        threshold: i.threshold,
        amodal: false,
        prior_weight: 0.0,
        ..ScoreOptions::default()
    };
    let count = |plane: &[f32]| plane.iter().filter(|&&p| p > i.threshold).count();
    let mut scorer = Scorer::new(scene, &obs, i.camera, i.crop, None, options)?;
    let score = scorer.score(pose)?;
    let ratio =
        |pixels: usize| (pixels > 0).then(|| (score.rendered as f64 / pixels as f64).sqrt());
    Ok(Agreement {
        mask_iou: score.mask_iou,
        visible_size_ratio: ratio(count(&obs.prob)),
        amodal_size_ratio: match (&obs.amodal, i.amodal) {
            (Some(a), true) => ratio(count(a)),
            _ => None,
        },
    })
}
