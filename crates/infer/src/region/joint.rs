//! The region term joined with the coordinate-map network's pose: one refinement used by the
//! single-frame pipeline (`--refine region`) and by the tracker's followed frames.
//!
//! Joint, not in sequence: from a start pose, the Newton steps maximise the region term's
//! log-likelihood plus a Gaussian on the pose centred on the network's pose, with the PnP
//! covariance (the (μ, ν) correspondences' reprojection cost linearised at its optimum) plus a
//! floor for what that covariance does not state: the network's own error, correlated over the
//! crop, which moves its rotation by degrees where the fit's covariance says tenths (between two
//! re-views 0.3° apart the network's pose differs by 2–13°, docs/video.md). On the follow test's
//! re-views (`incusreg-track`'s tests/follow.rs) with floors of 2° and 0.1 mm, started from the
//! network's pose, the joint pose jumped 6–13° from the prediction; with 10° the median motion
//! error was 3.13°, with 30° 2.29°: the network's rotation mostly hurts, its position and depth
//! hold. The region term pins what the silhouette shows (in-plane rotation and position, the
//! tilts through the outline's change); the network's term holds the depth, which moves the
//! contour by a fraction of a pixel a millimetre at the microscope's distance.

use image::RgbImage;
use incusreg_pnp::Pose;
use nalgebra::{Matrix6, Vector3};

use super::{PoseAnchor, RegionOptions, RegionRefined, RegionRun, RegionTerm};
use crate::InferError;

/// Settings of the joint refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct JointOptions {
    pub term: RegionOptions,
    /// Floors of the network pose's standard deviations in the joint term: rotation (degrees)
    /// and the reference point's position per axis (mm).
    pub network_rotation_std_deg: f64,
    pub network_position_std_mm: f64,
    /// A floor of the network's depth (the reference point's camera z) as a fraction of it, added
    /// to `network_position_std_mm` along the optical axis.
    pub network_depth_std_fraction: f64,
    /// Fewer lines than this and the region term has nothing to say (the network's pose stands).
    pub min_lines: usize,
}

impl Default for JointOptions {
    fn default() -> Self {
        JointOptions {
            term: RegionOptions::default(),
            // Chosen on the follow test's one sequence (module documentation).
            network_rotation_std_deg: 30.0,
            network_position_std_mm: 0.5,
            network_depth_std_fraction: 0.0,
            min_lines: 50,
        }
    }
}

/// The outcome of [`refine_joint`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joined {
    pub refined: RegionRefined,
    /// The joint covariance of (ω, the reference point): the inverse of both terms' information.
    pub covariance: Matrix6<f64>,
}

/// Refine from `start` on `term`'s colour statistics (its histograms learnt) joined with the
/// network's pose `network` and its PnP `covariance` of (ω, the reference point), rotating about
/// `reference` (object frame). `None` when the region term saw fewer than `o.min_lines` lines or a
/// covariance cannot be inverted.
#[allow(clippy::too_many_arguments)]
pub fn refine_joint(
    term: &mut RegionTerm,
    frame: &RgbImage,
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    k: &incusreg_pnp::Intrinsics,
    start: &Pose,
    network: &Pose,
    covariance: &Matrix6<f64>,
    reference: &Vector3<f64>,
    o: &JointOptions,
) -> Result<Option<Joined>, InferError> {
    let mut run = term.start(frame, k, start)?;
    join_network(
        term, &mut run, frame, vertices, triangles, k, network, covariance, reference, o,
    )
}

/// The rest of a region refinement under way (`run`, started and perhaps iterated without the
/// network's pose: the tracker runs its first iterations while the network runs) with the
/// network's pose as the anchor of its remaining iterations; `None` as [`refine_joint`].
#[allow(clippy::too_many_arguments)]
pub fn join_network(
    term: &mut RegionTerm,
    run: &mut RegionRun,
    frame: &RgbImage,
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    k: &incusreg_pnp::Intrinsics,
    network: &Pose,
    covariance: &Matrix6<f64>,
    reference: &Vector3<f64>,
    o: &JointOptions,
) -> Result<Option<Joined>, InferError> {
    let Some(anchor) = network_anchor(network, covariance, reference, o) else {
        return Ok(None);
    };
    let all = term.options().iterations;
    term.iterate(
        run,
        frame,
        vertices,
        triangles,
        k,
        reference,
        all,
        Some(&anchor),
    )?;
    let r = *run.refined();
    if r.lines < o.min_lines {
        return Ok(None);
    }
    Ok((r.information + anchor.information)
        .try_inverse()
        .map(|covariance| Joined {
            refined: r,
            covariance,
        }))
}

/// The network's pose as a Gaussian on the pose: its PnP covariance with the floors of `o`
/// (module documentation); `None` when that cannot be inverted.
fn network_anchor(
    network: &Pose,
    covariance: &Matrix6<f64>,
    reference: &Vector3<f64>,
    o: &JointOptions,
) -> Option<PoseAnchor> {
    let mut floored = *covariance;
    let (r2, p2) = (
        o.network_rotation_std_deg.to_radians().powi(2),
        o.network_position_std_mm.powi(2),
    );
    for i in 0..3 {
        floored[(i, i)] += r2;
        floored[(i + 3, i + 3)] += p2;
    }
    let depth = (network.rotation * reference + network.translation).z;
    floored[(5, 5)] += (o.network_depth_std_fraction * depth).powi(2);
    Some(PoseAnchor {
        pose: *network,
        information: floored.try_inverse()?,
    })
}
