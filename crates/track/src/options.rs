//! The tracker's settings: the pipeline's options in its two modes, the refinement of tracked
//! frames, the filter's noise and the loss thresholds.

use incusreg_infer::select::SelectOptions;
use incusreg_infer::{EstimatorOptions, EstimatorSettings, InferError, RefineMode, SessionOptions};

use crate::filter::FilterOptions;
use crate::lost::LostOptions;
use crate::region::RegionTracking;

/// What a re-acquisition crops from after a loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reacquire {
    /// The locator on the whole frame.
    Locator,
    /// The box or mask the track started from (a microscope that does not move much, without a
    /// locator); a track started from a pose uses the locator.
    Start,
}

#[derive(Debug, Clone)]
pub struct TrackerOptions {
    /// The pipeline on acquisition: its accuracy mode (test-time augmentation and the thorough
    /// render-and-compare refinement).
    pub acquire: EstimatorOptions,
    /// The pipeline on a tracked frame: one network run on the predicted crop, robust PnP (with
    /// the region term at most `TRACKED_RANSAC_HYPOTHESES` of RANSAC), no refinement (the
    /// tracker's own refinement follows, seeded with the prediction).
    pub follow: EstimatorOptions,
    /// The refinement of tracked frames (the fast mode, scoring the PnP pose, the seeded fit and
    /// the prediction; the visible silhouette, so the network skips its amodal decoders), or none.
    pub refine: Option<SelectOptions>,
    /// The region term on tracked frames (`crate::region`: SRT3D's colour statistics along the
    /// mesh's projected contour, joint with the network's pose), or none. `filter`'s measurement
    /// floors go with it ([`RegionTracking::filter`]); without it, `FilterOptions::default()`.
    pub region: Option<RegionTracking>,
    pub filter: FilterOptions,
    pub lost: LostOptions,
    pub reacquire: Reacquire,
}

impl TrackerOptions {
    /// The tracker's options from a user's pipeline settings (thresholds, weights, prior,
    /// threads; `tta` and `refine` off, else an error: the tracker chooses them): acquisition
    /// with `tta` and `refine = thorough`, tracked frames with neither, then refined in the fast
    /// mode when `refine_tracked` (`None`: only without
    /// the region term, see [`refines_tracked_frames`]), and with the region term (SRT3D's colour
    /// statistics, `crate::region`) when `region_term`.
    pub fn from_settings(
        settings: &EstimatorSettings,
        session: SessionOptions,
        refine_tracked: Option<bool>,
        region_term: bool,
    ) -> Result<TrackerOptions, InferError> {
        // The tracker chooses both per frame: a setting of the user's would be silently overruled.
        if settings.tta {
            return Err(InferError::InvalidOption {
                option: "tta",
                value: "true".into(),
                expected: "false: the tracker acquires with it and tracks without",
            });
        }
        if settings.refine != RefineMode::Off {
            return Err(InferError::InvalidOption {
                option: "refine",
                value: format!("{:?}", settings.refine.name()),
                expected: "\"off\": the tracker acquires with \"thorough\" and chooses the tracked \
                           frames' refinement itself (track_refine)",
            });
        }
        let refine_tracked = refine_tracked.unwrap_or_else(|| refines_tracked_frames(region_term));
        let acquire = EstimatorSettings {
            tta: true,
            refine: RefineMode::Thorough,
            ..settings.clone()
        }
        .options(session.clone())?;
        let mut follow = EstimatorSettings {
            tta: false,
            refine: RefineMode::Off,
            ..settings.without_refinement()
        }
        .options(session.clone())?;
        if region_term {
            follow.pnp.max_iterations = follow.pnp.max_iterations.min(TRACKED_RANSAC_HYPOTHESES);
        }
        let refine = match refine_tracked {
            false => None,
            true => EstimatorSettings {
                tta: false,
                refine: RefineMode::Fast,
                visible_silhouette: true,
                ..settings.clone()
            }
            .options(session)?
            .refine
            .map(tracked_hypotheses),
        };
        Ok(TrackerOptions {
            acquire,
            follow,
            refine,
            region: region_term.then(RegionTracking::default),
            filter: match region_term {
                true => RegionTracking::default().filter(),
                false => FilterOptions::default(),
            },
            lost: LostOptions::default(),
            reacquire: Reacquire::Locator,
        })
    }
}

/// ONNX Runtime's threads per operator for a tracker's networks when the user sets none: one while
/// the region term runs beside the network on the other core, else one per core. Two threads then
/// contend with the term for two cores (ONNX Runtime's workers spin while they wait): on the 5997
/// re-view's first 60 frames, in four alternating pairs of runs, a tracked frame took a median of
/// 30.4 ms with one thread against 38.8 ms with two (p95 32–42 against 45–50 ms; the network 21–23
/// against 24–28 ms, the term 17–19 against 24–37 ms), the acquisition about the same
/// (2.1–2.2 s against 1.9–2.4 s; 2026-12-22, docs/video.md).
pub fn network_threads(threads: Option<usize>, region_term: bool) -> Option<usize> {
    threads.or(region_term.then_some(1))
}

/// RANSAC's hypotheses on a tracked frame with the region term (acquisition keeps the pipeline's
/// 1000). The fit seeded by the prediction (`crate::seeded`) is the hypothesis that wins on a
/// tracked frame; RANSAC's stands for a jump (a cut), which 100 samples of 6 find with a
/// probability of 79 % at an inlier ratio of 0.5 and 99 % at 0.6. At low inlier ratios the
/// adaptive stop ran to the pipeline's 1000 on tracked frames, up to 60 ms of PnP on the follow
/// test's frames (2026-12-21, docs/video.md).
pub(crate) const TRACKED_RANSAC_HYPOTHESES: usize = 100;

/// Whether tracked frames get the fast render-and-compare refinement by default: only without the
/// region term. With it, the refinement's ~45 crop renders cost about 65 ms a frame and do not
/// help: over the six re-view sequences of `tests/follow_many.rs` a median motion / path error of
/// 2.60° / 9.2 px with it, 2.36° / 9.1 px without, 113 against 48 ms a tracked frame
/// (2026-12-21, docs/video.md). Without the term the network's pose is the measurement, and the
/// refinement is what checks it against the silhouette.
pub fn refines_tracked_frames(region_term: bool) -> bool {
    !region_term
}

/// The fast refinement of a tracked frame leaves out the viewing prior's mean placed at 12 rolls
/// about the optical axis (and their mirror partners): a start from nothing, which acquisition
/// has, while a tracked frame has the prediction. They were 24 of a frame's 36 hypotheses and cost
/// 72 of its ~118 renders (4 renders to place each roll, one to score each hypothesis); on the
/// follow test's re-views (`tests/follow.rs`) none of them ever won: the tracked poses are the
/// same to the last digit.
fn tracked_hypotheses(mut select: SelectOptions) -> SelectOptions {
    select.hypotheses.prior_pose = false;
    select
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tracker_takes_the_users_weights_and_refuses_a_mode_it_chooses_itself() {
        let options = |s: EstimatorSettings| {
            TrackerOptions::from_settings(&s, SessionOptions::default(), None, true)
        };
        for (s, name) in [
            (
                EstimatorSettings {
                    tta: true,
                    ..EstimatorSettings::default()
                },
                "tta",
            ),
            (
                EstimatorSettings {
                    refine: RefineMode::Fast,
                    ..EstimatorSettings::default()
                },
                "refine",
            ),
        ] {
            match options(s) {
                Err(InferError::InvalidOption { option, .. }) => assert_eq!(option, name),
                other => panic!("{name}: {other:?}"),
            }
        }
        // A weight of the refinement reaches acquisition, which refines; the tracked frames,
        // which do not, run without it instead of refusing it.
        let o = options(EstimatorSettings {
            prior_weight: 0.2,
            ..EstimatorSettings::default()
        })
        .unwrap();
        assert_eq!(o.acquire.refine.unwrap().score.prior_weight, 0.2);
        assert!(o.follow.refine.is_none());
    }
}
