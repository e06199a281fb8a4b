//! Stage 6 (with `refine = region`): the region term on the frame's own colours (SRT3D's
//! statistics along the patient mesh's projected contour, `crate::region`), joined with the
//! network's pose (`crate::region::refine_joint`), from the pose of stage 5.
//!
//! A single frame has no earlier pose to learn the colour histograms at, so they are learnt at
//! the pipeline's own pose: where that pose is off, the foreground samples near the contour hold
//! some background and the refinement pulls less. Each round learns them anew at the last
//! round's pose (a better pose, cleaner statistics) and refines again from it; the anchor stays
//! the network's pose throughout, so the rounds do not walk away from what the network saw.

use image::RgbImage;
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::Vector3;

use super::{Estimator, FrameEstimate, Patient};
#[cfg(test)]
#[path = "region_tests.rs"]
mod tests;
use crate::InferError;
use crate::region::{JointOptions, RegionTerm, refine_joint};

/// Settings of the single-frame region refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionStage {
    pub joint: JointOptions,
    /// Rounds of learning the histograms at the current pose and refining from it.
    pub rounds: usize,
}

impl Default for RegionStage {
    /// Chosen on 20 rendered phantom views (`render_demo` seeds 2000–2019), not the 20 (seeds
    /// 1000–1019) docs/results.md reports, with the shipped phantom models and the box of the
    /// visible region: rotation median / p75 and depth median over the views.
    ///
    /// | settings | rotation | depth |
    /// |---|---|---|
    /// | `--refine fast` (no region term) | 7.36° / 10.4° | 1.75 % |
    /// | the tracker's (λ_z = λ_t, no depth floor), 2 rounds | 2.04° / 5.94° | 1.73 % |
    /// | λ_z = 10⁻⁴ px², depth floor 5 %, 1 round | 2.04° / 6.10° | 0.54 % |
    /// | the same, 2 rounds | 0.27° / 1.64° | 0.19 % |
    /// | the same, 3 rounds | 0.15° / 1.18° | 0.19 % |
    /// | **the same, 4 rounds** | **0.16° / 0.82°** | **0.17 %** |
    /// | the same, 6 rounds | 0.15° / 0.48° | 0.17 % |
    ///
    /// A round costs about 25 ms (a frame: about 400 ms with the network and the fast refinement
    /// on this 2-core machine).
    fn default() -> Self {
        let mut joint = JointOptions::default();
        joint.term.tikhonov_depth_px2 = 1e-4;
        joint.network_depth_std_fraction = 0.05;
        RegionStage { joint, rounds: 4 }
    }
}

impl RegionStage {
    /// These settings with the depth held where the start has it, as the tracker holds it (λ_z
    /// = λ_t, no depth floor): with a measured depth (`pose --depth`), which the fast refinement
    /// before this stage has already weighed against the image, the silhouette's scale must not
    /// move it.
    pub fn holding_depth(&self) -> RegionStage {
        let mut o = self.clone();
        o.joint.term.tikhonov_depth_px2 = o.joint.term.tikhonov_translation_px2;
        o.joint.network_depth_std_fraction = 0.0;
        o
    }
}

/// What the region refinement did on a frame (the pose JSON's `region_term`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionSummary {
    /// Rounds that refined the pose (0: the region term had nothing to say, the pose stands).
    pub rounds: usize,
    /// Correspondence lines of the last round's last iteration.
    pub lines: usize,
    /// RMS of the lines' `(d − μ)/σ` at the last round's last linearisation.
    pub rms_sigmas: f64,
    /// How far the region term moved the pose: rotation (degrees) and the reference point
    /// (mm, camera frame).
    pub moved_deg: f64,
    pub moved_mm: f64,
}

impl Estimator {
    /// Refine the pose of `est` on the frame's colours when `refine = region` and it has a pose.
    /// Returns whether it ran.
    pub(super) fn region_frame(
        &self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        est: &mut FrameEstimate,
    ) -> Result<bool, InferError> {
        let (Some(o), Ok(r)) = (&self.options.region, &mut est.outcome) else {
            return Ok(false);
        };
        let measured_depth = self
            .options
            .refine
            .as_ref()
            .is_some_and(|s| s.score.depth.is_some());
        let held;
        let o = if measured_depth {
            held = o.holding_depth();
            &held
        } else {
            o
        };
        let reference = inlier_centroid(&est.correspondences.object, &r.inliers);
        let (pose, summary) = refine_in_rounds(
            frame,
            &patient.vertices,
            &patient.triangles,
            k,
            &r.pose,
            &r.covariance,
            &reference,
            o,
        )?;
        // The quality figures (σ, covariance, inliers) stay those of the correspondences' fit, as
        // with the render-and-compare refinement; the reprojection error is the new pose's.
        if summary.rounds > 0 {
            r.pose = pose;
            r.rmse_px = super::refinement::inlier_rmse(&pose, &est.correspondences, &r.inliers, k);
        }
        est.region = Some(summary);
        Ok(true)
    }
}

/// The rounds of `o` from the network's pose `network` (its PnP `covariance` of (ω, the
/// reference point)), rotating about `reference` (object frame): the refined pose (`network`
/// when no round refined) and what was done.
#[allow(clippy::too_many_arguments)]
pub(crate) fn refine_in_rounds(
    frame: &RgbImage,
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    k: &Intrinsics,
    network: &Pose,
    covariance: &nalgebra::Matrix6<f64>,
    reference: &Vector3<f64>,
    o: &RegionStage,
) -> Result<(Pose, RegionSummary), InferError> {
    let mut pose = *network;
    let mut summary = RegionSummary {
        rounds: 0,
        lines: 0,
        rms_sigmas: f64::NAN,
        moved_deg: 0.0,
        moved_mm: 0.0,
    };
    for _ in 0..o.rounds {
        let mut term = RegionTerm::new(o.joint.term.clone())?;
        if !term.learn(frame, vertices, triangles, k, &pose)? {
            break;
        }
        let Some(j) = refine_joint(
            &mut term, frame, vertices, triangles, k, &pose, network, covariance, reference,
            &o.joint,
        )?
        else {
            break;
        };
        pose = j.refined.pose;
        summary.rounds += 1;
        summary.lines = j.refined.lines;
        summary.rms_sigmas = j.refined.rms_sigmas;
    }
    (summary.moved_deg, summary.moved_mm) = moved(network, &pose, reference);
    Ok((pose, summary))
}

/// The mean of the inlier object points (all of them when none is flagged).
fn inlier_centroid(points: &[nalgebra::Point3<f64>], inliers: &[bool]) -> Vector3<f64> {
    let (mut sum, mut n) = (Vector3::zeros(), 0usize);
    for (i, p) in points.iter().enumerate() {
        if inliers.get(i).copied().unwrap_or(true) {
            sum += p.coords;
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

/// Rotation angle (degrees) between two poses and the distance (mm) between their images of
/// `reference`.
fn moved(a: &Pose, b: &Pose, reference: &Vector3<f64>) -> (f64, f64) {
    let angle = (a.rotation.inverse() * b.rotation).angle().to_degrees();
    let pa = a.rotation * reference + a.translation;
    let pb = b.rotation * reference + b.translation;
    (angle, (pa - pb).norm())
}
