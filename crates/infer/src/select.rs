//! Selection among the pose hypotheses of a frame by render-and-compare (Zhang et al. give one
//! PnP pose; a nearly orthographic patch needs several, `crate::hypotheses`): every hypothesis is
//! scored (`crate::score`), the best are refined (`crate::refine`), and the lowest cost wins, with
//! the runner-up's as a margin that flags ambiguous frames.

use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::Vector3;

use crate::hypotheses::{self, CorrespondenceView, HypothesisInputs, HypothesisSource};
use crate::prior::{ViewingPrior, rotation_angle};
use crate::recess::RecessCue;
use crate::refine::{RefineOptions, Refined, refine_pose};
use crate::score::{MappedScene, Observation, Score, ScoreOptions, Scorer};
use crate::{Crop, InferError};

/// Speed / thoroughness of [`select_and_refine`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Score every hypothesis, refine the best one (`refine_top`).
    Fast,
    /// Add perturbations of the best hypothesis and refine every hypothesis.
    Thorough,
}

/// Settings of [`select_and_refine`].
#[derive(Debug, Clone, PartialEq)]
pub struct SelectOptions {
    pub mode: Mode,
    pub score: ScoreOptions,
    pub refine: RefineOptions,
    /// Hypotheses refined in [`Mode::Fast`], best initial score first.
    pub refine_top: usize,
    /// Two refined hypotheses closer than this (degrees) are the same answer (for the runner-up).
    pub same_deg: f64,
    /// Flag a pose whose margin over the runner-up is below this (score units).
    pub flag_margin: f64,
    /// Flag a pose whose direction of view lies more than this many σ_d from the viewing prior's
    /// mean axis (with a prior): on the held-out re-views, poses that far off were the gross
    /// errors (docs/results.md, "Flags").
    pub flag_prior_sigmas: f64,
    pub hypotheses: hypotheses::HypothesisOptions,
    /// Weight of the facial-recess cue (`crate::recess`) added to each hypothesis' cost when the
    /// inputs carry one.
    pub recess_weight: f64,
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions {
            mode: Mode::Fast,
            score: ScoreOptions::default(),
            refine: RefineOptions::default(),
            refine_top: 1,
            same_deg: 5.0,
            flag_margin: 0.05,
            flag_prior_sigmas: 2.0,
            hypotheses: hypotheses::HypothesisOptions::default(),
            recess_weight: 0.2,
        }
    }
}

/// What the pipeline hands over for one frame.
#[derive(Debug, Clone, Copy)]
pub struct SelectInputs<'a> {
    pub scene: &'a MappedScene,
    pub crop: &'a Crop,
    /// The coordinate-map network's `[3, S, S]` output on the crop.
    pub network_output: &'a [f32],
    /// Crop pixels that may be the incus (e.g. inside a user mask); `None` for all.
    pub allowed: Option<&'a [bool]>,
    /// The frame camera.
    pub camera: &'a Intrinsics,
    /// The frame's 2D–3D correspondences (for RANSAC alternatives and the confident core).
    pub correspondences: Option<CorrespondenceView<'a>>,
    /// Poses already found (e.g. the robust PnP result).
    pub candidates: &'a [Pose],
    pub prior: Option<&'a ViewingPrior>,
    /// The facial-recess cue of the frame (nerve and chorda of the patient), if any.
    pub recess: Option<&'a RecessCue<'a>>,
    pub options: &'a SelectOptions,
}

impl SelectInputs<'_> {
    fn hypothesis_inputs(&self) -> HypothesisInputs<'_> {
        HypothesisInputs {
            scene: self.scene,
            camera: self.camera,
            correspondences: self.correspondences,
            candidates: self.candidates,
            prior: self.prior,
        }
    }
}

/// One hypothesis' scores.
#[derive(Debug, Clone, PartialEq)]
pub struct HypothesisScore {
    pub source: HypothesisSource,
    pub initial_pose: Pose,
    pub initial: Score,
    /// After refinement, when it was refined.
    pub refined: Option<Refined>,
}

impl HypothesisScore {
    /// The refined pose and score when refined, else the initial ones.
    pub fn best(&self) -> (Pose, Score) {
        match &self.refined {
            Some(r) => (r.pose, r.score),
            None => (self.initial_pose, self.initial),
        }
    }
}

/// The selected pose with its confidence figures.
#[derive(Debug, Clone, PartialEq)]
pub struct SelectResult {
    pub pose: Pose,
    /// Index into `hypotheses` of the winner.
    pub winner: usize,
    pub source: HypothesisSource,
    pub score: Score,
    /// The best hypothesis more than `same_deg` away from the winner.
    pub runner_up: Option<usize>,
    pub runner_up_score: Option<f64>,
    /// Runner-up cost − winner cost (∞ without a distinct runner-up).
    pub margin: f64,
    /// The margin is below `flag_margin`: the frame's pose is ambiguous.
    pub ambiguous: bool,
    /// The direction of view lies more than `flag_prior_sigmas` σ_d from the prior's mean axis.
    pub unusual_view: bool,
    /// `ambiguous` or `unusual_view`: the pose should not be trusted without a look.
    pub flagged: bool,
    pub hypotheses: Vec<HypothesisScore>,
    /// Renders done (each ≈ one 64 × 64 rasterisation of the scene).
    pub renders: usize,
    /// The winner's facial-recess cost (`crate::recess`), when the cue was used and defined.
    pub recess: Option<f64>,
    /// The winner's cost as ranked: `score.cost` plus the weighted recess cost.
    pub cost: f64,
}

/// Generate the hypotheses of a frame, score them all by render-and-compare, refine the best ones
/// and pick the winner (lowest cost), with the runner-up's score as a confidence margin.
///
/// Errors on inconsistent input (output size, crop, camera); `Ok(None)` when the network sees no
/// incus or no hypothesis can be made.
pub fn select_and_refine(inputs: &SelectInputs<'_>) -> Result<Option<SelectResult>, InferError> {
    let opts = inputs.options;
    let Some(obs) = observation(inputs)? else {
        return Ok(None);
    };
    let mut sc = scorer(inputs, &obs)?;
    let mut hyps = hypotheses::generate(&mut sc, &inputs.hypothesis_inputs(), &opts.hypotheses)?;
    if hyps.is_empty() {
        return Ok(None);
    }
    if let Some(d) = opts.score.depth {
        // A measured depth places every hypothesis: slid along the ray through its region
        // centroid to the measured depth, it keeps its image position and rotation.
        for h in &mut hyps {
            h.pose = at_depth(&h.pose, &inputs.scene.region_centroid, d.depth_mm);
        }
    }
    let mut scored: Vec<HypothesisScore> = Vec::with_capacity(hyps.len());
    for h in hyps.drain(..) {
        let s = sc.score(&h.pose)?;
        scored.push(HypothesisScore {
            source: h.source,
            initial_pose: h.pose,
            initial: s,
            refined: None,
        });
    }
    if opts.mode == Mode::Thorough {
        let best = argmin(scored.iter().map(|h| h.initial.cost));
        let base = scored[best].initial_pose;
        for p in hypotheses::perturbations(
            &base,
            &inputs.scene.region_centroid,
            opts.hypotheses.perturbation_deg,
        ) {
            let s = sc.score(&p)?;
            scored.push(HypothesisScore {
                source: HypothesisSource::Perturbed { of: best },
                initial_pose: p,
                initial: s,
                refined: None,
            });
        }
    }
    // The recess cue joins the cost; where it is undefined (nerve or chorda out of view) it takes
    // the uninformative value 1 (a gap as bright as the frame's median).
    let recess_cost = |pose: &Pose| -> Result<(f64, Option<f64>), InferError> {
        match inputs.recess.filter(|_| opts.recess_weight > 0.0) {
            Some(cue) => {
                let c = cue.cost(pose, inputs.camera)?;
                Ok((opts.recess_weight * c.unwrap_or(1.0), c))
            }
            None => Ok((0.0, None)),
        }
    };
    let initial_recess: Vec<(f64, Option<f64>)> = scored
        .iter()
        .map(|h| recess_cost(&h.initial_pose))
        .collect::<Result<_, _>>()?;
    let mut order: Vec<usize> = (0..scored.len()).collect();
    order.sort_by(|&a, &b| {
        (scored[a].initial.cost + initial_recess[a].0)
            .total_cmp(&(scored[b].initial.cost + initial_recess[b].0))
    });
    let refine_count = match opts.mode {
        Mode::Fast => opts.refine_top.min(order.len()),
        Mode::Thorough => order.len(),
    };
    for &i in order.iter().take(refine_count) {
        let init = scored[i].initial_pose;
        scored[i].refined = Some(refine_pose(&mut sc, &init, &opts.refine)?);
    }
    let best: Vec<(Pose, Score)> = scored.iter().map(|h| h.best()).collect();
    // Only the refined hypotheses moved: the others keep their initial recess cost.
    let recess: Vec<(f64, Option<f64>)> = scored
        .iter()
        .zip(&best)
        .zip(&initial_recess)
        .map(|((h, b), &initial)| match h.refined {
            Some(_) => recess_cost(&b.0),
            None => Ok(initial),
        })
        .collect::<Result<_, _>>()?;
    let total: Vec<f64> = best
        .iter()
        .zip(&recess)
        .map(|(b, r)| b.1.cost + r.0)
        .collect();
    let winner = argmin(total.iter().copied());
    let (pose, score) = best[winner];
    let runner_up = (0..best.len())
        .filter(|&i| {
            i != winner
                && rotation_angle(&best[i].0.rotation, &pose.rotation).to_degrees() > opts.same_deg
        })
        .min_by(|&a, &b| total[a].total_cmp(&total[b]));
    let runner_up_score = runner_up.map(|i| total[i]);
    let margin = runner_up_score.map_or(f64::INFINITY, |c| c - total[winner]);
    let ambiguous = margin < opts.flag_margin;
    let unusual_view = match (inputs.prior, score.prior_deg) {
        (Some(p), Some(deg)) => deg > opts.flag_prior_sigmas * p.spread_deg,
        _ => false,
    };
    Ok(Some(SelectResult {
        pose,
        winner,
        source: scored[winner].source,
        score,
        runner_up,
        runner_up_score,
        margin,
        ambiguous,
        unusual_view,
        flagged: ambiguous || unusual_view,
        hypotheses: scored,
        renders: sc.renders,
        recess: recess[winner].1,
        cost: total[winner],
    }))
}

/// Refine one given start the way [`select_and_refine`] refines its hypotheses (same observation,
/// score and settings; slid to the measured depth first when there is one). For diagnostics: a
/// start at the true pose shows where the score's own minimum lies (`incusreg eval --oracle
/// truth-start`). `Ok(None)` when the network sees no incus.
pub fn refine_from(inputs: &SelectInputs<'_>, start: &Pose) -> Result<Option<Refined>, InferError> {
    let Some(obs) = observation(inputs)? else {
        return Ok(None);
    };
    let mut sc = scorer(inputs, &obs)?;
    let start = match inputs.options.score.depth {
        Some(d) => at_depth(start, &inputs.scene.region_centroid, d.depth_mm),
        None => *start,
    };
    refine_pose(&mut sc, &start, &inputs.options.refine).map(Some)
}

/// The network's observation of the crop; `None` when it sees no incus.
fn observation(inputs: &SelectInputs<'_>) -> Result<Option<Observation>, InferError> {
    let obs = Observation::from_network_output(
        inputs.network_output,
        inputs.crop.size,
        inputs.options.score.threshold,
        inputs.allowed,
    )?;
    Ok((obs.count > 0).then_some(obs))
}

fn scorer<'a>(inputs: &SelectInputs<'a>, obs: &'a Observation) -> Result<Scorer<'a>, InferError> {
    Scorer::new(
        inputs.scene,
        obs,
        inputs.camera,
        inputs.crop,
        inputs.prior,
        inputs.options.score,
    )
}

/// `pose` slid along the camera ray through the object point `centroid` until that point lies at
/// depth `z` (unchanged when it lies behind the camera).
fn at_depth(pose: &Pose, centroid: &Vector3<f64>, z: f64) -> Pose {
    let c = pose.rotation * centroid + pose.translation;
    if c.z <= 0.0 {
        return *pose;
    }
    Pose::new(pose.rotation, pose.translation + c * (z / c.z - 1.0))
}

fn argmin(costs: impl Iterator<Item = f64>) -> usize {
    costs
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn at_depth_slides_the_pose_along_the_centroids_ray() {
        let pose = Pose::new(
            Rotation3::from_euler_angles(0.3, -0.2, 1.1),
            Vector3::new(2.0, -1.0, 500.0),
        );
        let c = Vector3::new(0.5, 1.5, -0.7);
        let moved = at_depth(&pose, &c, 650.0);
        let (a, b) = (
            pose.rotation * c + pose.translation,
            moved.rotation * c + moved.translation,
        );
        assert!((b.z - 650.0).abs() < 1e-9);
        // Same projection of the centroid, same rotation.
        assert!((a.x / a.z - b.x / b.z).abs() < 1e-12 && (a.y / a.z - b.y / b.z).abs() < 1e-12);
        assert_eq!(moved.rotation, pose.rotation);
    }
}
