//! Stage 5 (with `refine`): render-and-compare selection among pose hypotheses and refinement of
//! the winner (`crate::select`), which then replaces the PnP pose.

use image::RgbImage;
use incusreg_pnp::{Intrinsics, Pose};

use super::{Correspondences, Estimator, FrameEstimate, FrameProbe, Patient};
use crate::hypotheses::CorrespondenceView;
use crate::recess::RecessCue;
use crate::select::{SelectInputs, select_and_refine};
use crate::{Crop, InferError};

/// The outcome of the render-and-compare selection of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Refinement {
    /// The robust PnP pose before selection.
    pub pnp_pose: Pose,
    /// The winning hypothesis ("candidate 0" is the PnP pose).
    pub source: String,
    pub score: f64,
    pub runner_up_score: Option<f64>,
    /// Runner-up cost − winner cost (∞ without a distinct runner-up).
    pub margin: f64,
    /// The margin is small: the pose is ambiguous.
    pub ambiguous: bool,
    /// The direction of view is far (> 2 σ_d by default) from the viewing prior's mean.
    pub unusual_view: bool,
    /// Either of the two: look before trusting the pose.
    pub flagged: bool,
    pub hypotheses: usize,
    /// Angle (degrees) of the winner's rotation to the viewing prior's mean, when a prior is used.
    pub prior_deg: Option<f64>,
    /// The winner's facial-recess cost, when the cue is used and defined (lower: darker gap).
    pub recess: Option<f64>,
    /// With a measured depth: the winner's distance from it, `ln(z/z₀)/σ`.
    pub depth_sigmas: Option<f64>,
}

impl Refinement {
    /// Why the pose is flagged: "ambiguous" (small margin), "unusual view" (far from the prior).
    pub fn flags(&self) -> Vec<&'static str> {
        [
            self.ambiguous.then_some("ambiguous"),
            self.unusual_view.then_some("unusual view"),
        ]
        .into_iter()
        .flatten()
        .collect()
    }
}

impl Estimator {
    /// Select and refine the pose of `est` (which has a PnP pose) when refinement is on and the
    /// patient has a mapped scene; otherwise leave it. Returns whether it ran.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn refine_frame(
        &self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        crop: &Crop,
        allowed: Option<&[bool]>,
        est: &mut FrameEstimate,
        probe: &mut dyn FrameProbe,
    ) -> Result<bool, InferError> {
        let Some(select) = &self.options.refine else {
            return Ok(false);
        };
        self.refine_among(frame, patient, k, crop, allowed, est, &[], select, probe)
    }

    /// Select and refine the pose of `est` (which has a PnP pose, and a crop) among its PnP pose,
    /// the `seeds` (e.g. a tracker's prediction) and the hypotheses generated from them, with the
    /// selection settings `select` whatever the estimator's own; without a mapped scene, leave it.
    /// Returns whether it ran. `est` must come from a frame without a mask (a bbox or the
    /// locator): every crop pixel may be the incus.
    pub fn refine_seeded(
        &self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        est: &mut FrameEstimate,
        seeds: &[Pose],
        select: &crate::select::SelectOptions,
    ) -> Result<bool, InferError> {
        let Some(crop) = est.crop else {
            return Ok(false);
        };
        self.refine_among(frame, patient, k, &crop, None, est, seeds, select, &mut ())
    }

    #[allow(clippy::too_many_arguments)]
    fn refine_among(
        &self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        crop: &Crop,
        allowed: Option<&[bool]>,
        est: &mut FrameEstimate,
        seeds: &[Pose],
        select: &crate::select::SelectOptions,
        probe: &mut dyn FrameProbe,
    ) -> Result<bool, InferError> {
        let (Some(scene), Ok(r)) = (&patient.scene, &mut est.outcome) else {
            return Ok(false);
        };
        let c = &est.correspondences;
        let candidates: Vec<Pose> = std::iter::once(r.pose)
            .chain(seeds.iter().copied())
            .collect();
        let prior = self.prior();
        let cue = match &patient.recess {
            Some(a) => Some(RecessCue::new(frame, a)?),
            None => None,
        };
        let inputs = SelectInputs {
            scene,
            crop,
            network_output: &est.network_output,
            allowed,
            camera: k,
            correspondences: Some(CorrespondenceView {
                image: &c.image,
                object: &c.object,
                pixel: &c.pixel,
            }),
            candidates: &candidates,
            prior: prior.as_ref(),
            recess: cue.as_ref(),
            options: select,
        };
        if let Some(res) = select_and_refine(&inputs)? {
            probe.selected(&inputs, &res)?;
            est.refinement = Some(Refinement {
                pnp_pose: r.pose,
                source: res.source.name(),
                score: res.cost,
                runner_up_score: res.runner_up_score,
                margin: res.margin,
                ambiguous: res.ambiguous,
                unusual_view: res.unusual_view,
                flagged: res.flagged,
                hypotheses: res.hypotheses.len(),
                prior_deg: res.score.prior_deg,
                recess: res.recess,
                depth_sigmas: res.score.depth_sigmas,
            });
            r.pose = res.pose;
            r.rmse_px = inlier_rmse(&res.pose, c, &r.inliers, k);
        }
        Ok(true)
    }
}

/// RMS reprojection error (px) of `pose` over the inlier correspondences.
pub(super) fn inlier_rmse(
    pose: &Pose,
    c: &Correspondences,
    inliers: &[bool],
    k: &Intrinsics,
) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for ((img, obj), &inlier) in c.image.iter().zip(&c.object).zip(inliers) {
        if let (true, Some(p)) = (inlier, k.project(&pose.transform(obj).coords)) {
            sum += (p - img).norm_squared();
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}
