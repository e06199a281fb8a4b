//! The region term on tracked frames (`incusreg_infer::region`, SRT3D): the frame's own colours
//! along the patient mesh's projected contour, joined with the network's (μ, ν) fit
//! (`incusreg_infer::region::refine_joint`, whose documentation says how the floors were chosen),
//! started from the filter's prediction. The joint covariance is the filter's measurement
//! covariance. The colour histograms are learnt on acquisition at the acquired pose and blended in
//! after every tracked frame at the accepted (filtered) pose.

use image::RgbImage;
use incusreg_infer::region::{
    ContourSource, JointOptions, RegionOptions, RegionRefined, RegionTerm, refine_joint,
};
use incusreg_infer::{InferError, Patient};
use incusreg_pnp::{Intrinsics, PnpResult, Pose};

use crate::filter::FilterOptions;
use nalgebra::{Matrix6, Vector3};

/// The tracker's settings of the region term.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionTracking {
    /// The term and its join with the network's pose.
    pub joint: JointOptions,
    /// The filter's measurement floors with the region term ([`RegionTracking::filter`]).
    pub measurement_rotation_std_deg: f64,
    pub measurement_position_std_mm: f64,
}

impl Default for RegionTracking {
    fn default() -> Self {
        RegionTracking {
            // The contour from the mesh's edges seen through a 1/4 render: over the six re-view
            // sequences of tests/follow_many.rs a median motion error of 2.36° against 2.95° for
            // the rendered contour (both without the fast refinement), 48 against 88 ms a
            // tracked frame (2026-12-21, docs/video.md).
            joint: JointOptions {
                term: RegionOptions {
                    contour: ContourSource::MeshEdges {
                        visibility_downscale: 4,
                    },
                    ..RegionOptions::default()
                },
                ..JointOptions::default()
            },
            measurement_rotation_std_deg: 1.0,
            measurement_position_std_mm: 0.05,
        }
    }
}

impl RegionTracking {
    /// The filter's settings with the region term: its joint pose is measured to a fraction of
    /// a degree and a few hundredths of a millimetre laterally, so the floors that stood for the
    /// network's frame-to-frame disagreement (8°, 5 mm) come down to these.
    pub fn filter(&self) -> FilterOptions {
        FilterOptions {
            min_rotation_std_deg: self.measurement_rotation_std_deg,
            min_position_std_mm: self.measurement_position_std_mm,
            ..FilterOptions::default()
        }
    }
}

/// The region term's state on one track: its histograms (learnt from this track's frames).
#[derive(Debug, Clone)]
pub(crate) struct TrackRegion {
    settings: RegionTracking,
    term: RegionTerm,
}

impl TrackRegion {
    pub(crate) fn new(settings: &RegionTracking) -> Result<TrackRegion, InferError> {
        Ok(TrackRegion {
            term: RegionTerm::new(settings.joint.term.clone())?,
            settings: settings.clone(),
        })
    }

    /// Learn the histograms from `frame` at `pose` (set them on the first call, blend later).
    pub(crate) fn learn(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        pose: &Pose,
    ) -> Result<bool, InferError> {
        self.term
            .learn(frame, &patient.vertices, &patient.triangles, k, pose)
    }

    pub(crate) fn is_learnt(&self) -> bool {
        self.term.histograms().is_learnt()
    }

    /// The joint refinement from `start` (the prediction) of the region term and the network's
    /// pose (`network`: its pose and PnP covariance of (ω, the reference point)), rotating about the
    /// camera-frame point of `reference`, and the joint covariance
    /// (the inverse of both terms' information); `None` when the region term saw too few lines.
    pub(crate) fn refine(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        start: &Pose,
        network: &PnpResult,
        reference: &Vector3<f64>,
    ) -> Result<Option<(RegionRefined, Matrix6<f64>)>, InferError> {
        let joined = refine_joint(
            &mut self.term,
            frame,
            &patient.vertices,
            &patient.triangles,
            k,
            start,
            &network.pose,
            &network.covariance,
            reference,
            &self.settings.joint,
        )?;
        Ok(joined.map(|j| (j.refined, j.covariance)))
    }
}
