//! The region term on tracked frames (`incusreg_infer::region`, SRT3D): the frame's own colours
//! along the patient mesh's projected contour, joined with the network's (μ, ν) fit
//! (`incusreg_infer::region::refine_joint`, whose documentation says how the floors were chosen),
//! started from the filter's prediction. The joint covariance is the filter's measurement
//! covariance. The colour histograms are learnt on acquisition at the acquired pose and blended in
//! after every tracked frame at the accepted (filtered) pose.

use image::RgbImage;
use incusreg_infer::region::{
    ContourSource, JointOptions, RegionOptions, RegionRefined, RegionRun, RegionTerm, join_network,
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
    /// Correspondence iterations run from the prediction without the network's pose, beside
    /// the network (on another thread); the rest of `joint.term.iterations` are joined with it.
    pub unanchored_iterations: usize,
    /// Learn the histograms after a tracked frame from the refinement's last contour carried to
    /// the accepted pose (else from the contour found anew there).
    pub learn_from_refinement: bool,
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
                    // The edges found once a frame, at the prediction, and carried through the
                    // scales (2026-12-21, below).
                    contour_per_scale: false,
                    ..RegionOptions::default()
                },
                ..JointOptions::default()
            },
            measurement_rotation_std_deg: 1.0,
            measurement_position_std_mm: 0.05,
            // Six of the seven iterations beside the network, the contour found once, and the
            // histograms learnt from the refinement's contour: over the six re-view sequences of
            // tests/follow_many.rs 2.59° / 9.6 px against 2.36° / 9.1 px for the serial joint
            // refinement with three contours and one more to learn from (within the spread of
            // those sequences' variants, 2.35–2.84°), 43 against 77 ms a tracked frame in the
            // same run; on the rendered sequence 0.08° against 0.10° (2026-12-21, docs/video.md).
            unanchored_iterations: 6,
            learn_from_refinement: true,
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

    /// Learn after a tracked frame at the accepted `pose`: from `run`'s contour carried there
    /// with `learn_from_refinement`, else as [`TrackRegion::learn`].
    pub(crate) fn learn_after(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        run: Option<&RegionRun>,
        pose: &Pose,
    ) -> Result<bool, InferError> {
        match run {
            Some(run) if self.settings.learn_from_refinement => {
                self.term.learn_from_run(frame, run, k, pose)
            }
            _ => self.learn(frame, patient, k, pose),
        }
    }

    pub(crate) fn is_learnt(&self) -> bool {
        self.term.histograms().is_learnt()
    }

    /// A refinement from `start` (the prediction) on the region term alone, its first
    /// `unanchored_iterations` run: what a tracked frame does while the network runs.
    pub(crate) fn start(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        start: &Pose,
        reference: &Vector3<f64>,
    ) -> Result<RegionRun, InferError> {
        let mut run = self.term.start(frame, k, start)?;
        self.term.iterate(
            &mut run,
            frame,
            &patient.vertices,
            &patient.triangles,
            k,
            reference,
            self.settings.unanchored_iterations,
            None,
        )?;
        Ok(run)
    }

    /// The rest of `run` joined with the network's pose (`network`: its pose and PnP covariance
    /// of (ω, the reference point)), rotating about the camera-frame point of `reference`, and the
    /// joint covariance (the inverse of both terms' information); `None` when the region term saw
    /// too few lines.
    pub(crate) fn join(
        &mut self,
        run: &mut RegionRun,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        network: &PnpResult,
        reference: &Vector3<f64>,
    ) -> Result<Option<(RegionRefined, Matrix6<f64>)>, InferError> {
        let joined = join_network(
            &mut self.term,
            run,
            frame,
            &patient.vertices,
            &patient.triangles,
            k,
            &network.pose,
            &network.covariance,
            reference,
            &self.settings.joint,
        )?;
        Ok(joined.map(|j| (j.refined, j.covariance)))
    }
}
