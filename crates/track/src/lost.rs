//! When the track is lost: the frame gave no pose, the pose rests on too few correspondences
//! (PnP inliers collapsed: an instrument over the incus, the crop on the wrong thing), the visible
//! incus shrank to a fraction of what acquisition saw, or the pose lies beyond what the motion
//! model allows (the filter's innovation, in standard deviations: a cut, a jump to another
//! solution), or — with the region term, whose joint pose stays near the prediction when the
//! view jumps beyond its lines' reach — the network's own rotation does. Any of these and the
//! frame is not taken into the filter; the tracker re-acquires.

use incusreg_infer::FrameEstimate;

use crate::filter::Innovation;

/// The thresholds of the loss decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LostOptions {
    /// Fewer PnP inliers than this is a loss.
    pub min_inliers: usize,
    /// A lower inlier ratio (inliers / correspondences) is a loss.
    pub min_inlier_ratio: f64,
    /// Fewer visible crop pixels than this fraction of the acquisition frame's is a loss.
    pub min_visible_fraction: f64,
    /// An innovation beyond this many standard deviations (χ, 6 degrees of freedom; 5.0 is beyond
    /// the 99.99 % quantile) is a loss.
    pub max_innovation_sigmas: f64,
    /// With the region term, the floor of the network's rotation standard deviation (degrees)
    /// when its own pose is checked against the prediction (`lost_reason`'s `network`, at
    /// `max_innovation_sigmas`).
    pub network_rotation_std_deg: f64,
}

impl Default for LostOptions {
    fn default() -> Self {
        LostOptions {
            min_inliers: 30,
            min_inlier_ratio: 0.3,
            min_visible_fraction: 0.25,
            max_innovation_sigmas: 5.0,
            // The 300-frame re-view sequence's 60° cut is 5.8 σ at 15°; over the six re-view
            // sequences of tests/follow_many.rs the filter's 8° (its floor without the term)
            // re-acquired 11 times where the network's rotation flipped (6742's thin sliver
            // mostly), 15° 6 times (2026-12-21, docs/video.md).
            network_rotation_std_deg: 15.0,
        }
    }
}

/// Why a tracked frame loses the track, or `None` when it holds. `visible_at_acquisition`: the
/// visible crop pixels of the frame the track was acquired on; `innovation`: the measurement's
/// against the prediction; `network`: the network's own rotation against the prediction, with
/// the floor of its frame-to-frame disagreement, when the measurement is another (the region
/// term's joint pose).
pub fn lost_reason(
    o: &LostOptions,
    est: &FrameEstimate,
    visible_at_acquisition: usize,
    innovation: Option<&Innovation>,
    network: Option<&Innovation>,
) -> Option<String> {
    let r = match &est.outcome {
        Err(nf) => return Some(format!("no pose in the predicted crop: {}", nf.reason)),
        Ok(r) => r,
    };
    if r.inlier_count < o.min_inliers || r.inlier_ratio < o.min_inlier_ratio {
        return Some(format!(
            "PnP inliers collapsed: {} ({:.0} % of {})",
            r.inlier_count,
            100.0 * r.inlier_ratio,
            est.correspondences.image.len()
        ));
    }
    let seen = est.mask_pixels as f64 / visible_at_acquisition.max(1) as f64;
    if seen < o.min_visible_fraction {
        return Some(format!(
            "the visible incus shrank to {:.0} % of the acquisition's",
            100.0 * seen
        ));
    }
    // A NaN distance (a degenerate covariance) counts as a jump, hence not `>`.
    if let Some(i) = innovation
        && (i.mahalanobis.is_nan() || i.mahalanobis > o.max_innovation_sigmas)
    {
        return Some(format!(
            "the pose jumped beyond the motion model ({:.1} σ, {:.1}° from the prediction)",
            i.mahalanobis, i.rotation_deg
        ));
    }
    if let Some(i) = network
        && (i.mahalanobis.is_nan() || i.mahalanobis > o.max_innovation_sigmas)
    {
        return Some(format!(
            "the network's rotation jumped beyond the motion model ({:.1} σ, {:.1}° from the \
             prediction): a cut or another view",
            i.mahalanobis, i.rotation_deg
        ));
    }
    None
}
