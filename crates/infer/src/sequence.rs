//! A video as a sequence of frames: where each frame's crop comes from, and the smoothed pose.
//!
//! With the locator, the previous frame's visible-incus box places the next crop ([`BoxTracker`]):
//! the incus moves little between frames, and the locator (most of a frame's time on the default
//! path) runs again only after a frame without a pose and every [`BoxTracker::REFRESH`] + 1
//! frames, so that a track that drifted onto something else is let go. A mask or a box given for
//! the whole sequence places every crop instead. [`Sequence`] drives an [`Estimator`] over the
//! frames; `incusreg pose FRAME...` is a loop over it.

use image::RgbImage;
use incusreg_io::json;
use incusreg_pnp::{Intrinsics, Pose};
use serde_json::Value;

use crate::smooth::PoseSmoother;
use crate::{BBox, Estimator, FrameEstimate, Hint, InferError, Mask, Patient};

/// Tracks the incus box from frame to frame.
#[derive(Debug, Clone, Default)]
pub struct BoxTracker {
    last: Option<BBox>,
    /// Frames cropped from `last` since the locator last ran.
    tracked: usize,
}

impl BoxTracker {
    /// Frames cropped from the previous frame's box before the locator runs again regardless.
    pub const REFRESH: usize = 9;

    pub fn new() -> BoxTracker {
        BoxTracker::default()
    }

    /// The box to crop the next frame from, or `None`: run the locator. Call once per frame
    /// that is estimated.
    pub fn next_box(&mut self) -> Option<BBox> {
        match self.last {
            Some(b) if self.tracked < Self::REFRESH => {
                self.tracked += 1;
                Some(b)
            }
            _ => {
                self.tracked = 0;
                None
            }
        }
    }

    /// What the frame gave: with a pose, its visible box is the next frame's; without one (or
    /// for a frame that could not be estimated, `None`) the track is lost.
    pub fn record(&mut self, estimate: Option<&FrameEstimate>) {
        self.last = estimate
            .filter(|e| e.outcome.is_ok())
            .and_then(|e| e.visible_bbox);
    }
}

/// Where a frame's crop came from (`bbox_from` in the pose JSON).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxFrom {
    /// The mask given for the sequence.
    Mask,
    /// The box given for the sequence.
    BBox,
    /// The locator network.
    Locator,
    /// The previous frame's visible box ([`BoxTracker`]).
    Track,
}

impl BoxFrom {
    pub fn as_str(self) -> &'static str {
        match self {
            BoxFrom::Mask => "mask",
            BoxFrom::BBox => "bbox",
            BoxFrom::Locator => "locator",
            BoxFrom::Track => "track",
        }
    }
}

/// One frame of a [`Sequence`].
#[derive(Debug, Clone)]
pub struct SequenceFrame {
    pub estimate: FrameEstimate,
    pub bbox_from: BoxFrom,
    /// With smoothing, the smoothed pose (the estimate keeps the raw one).
    pub smoothed: Option<Pose>,
}

impl SequenceFrame {
    /// The pose to show: the smoothed one when smoothing, else the estimate's.
    pub fn pose(&self) -> Option<Pose> {
        match (&self.estimate.outcome, self.smoothed) {
            (Ok(_), Some(s)) => Some(s),
            (Ok(r), None) => Some(r.pose),
            (Err(_), _) => None,
        }
    }

    /// The frame's entry of the `incusreg pose` JSON (without its name and decoding time):
    /// [`FrameEstimate::to_json`] with `bbox_from`; with smoothing, the pose keys hold the
    /// smoothed pose and the raw one is kept under the same keys prefixed `raw_`.
    pub fn to_json(&self) -> Value {
        let mut e = self.estimate.to_json();
        e["bbox_from"] = json!(self.bbox_from.as_str());
        if let (Ok(r), Some(smoothed)) = (&self.estimate.outcome, &self.smoothed) {
            for (pose, prefix) in [(&r.pose, "raw_"), (smoothed, "")] {
                if let Value::Object(fields) = pose.to_bop_json() {
                    for (key, v) in fields {
                        e[format!("{prefix}{key}")] = v;
                    }
                }
            }
        }
        e
    }
}

/// Where the crops of a sequence come from: a mask or a box for every frame, or the locator
/// (tracked from frame to frame unless told not to).
#[derive(Debug, Clone)]
enum Source<'m> {
    /// The mask, with the bbox of its largest component computed once.
    Mask(&'m Mask, Option<BBox>),
    BBox(BBox),
    Locate(Option<BoxTracker>),
}

/// Drives an [`Estimator`] over the frames of a video.
#[derive(Debug, Clone)]
pub struct Sequence<'m> {
    source: Source<'m>,
    smoother: Option<PoseSmoother>,
}

impl<'m> Sequence<'m> {
    /// Every frame cropped from `mask` (its largest component) or `bbox` when given, else found
    /// by the locator, tracked from frame to frame when `track`. `smooth`: the smoothing
    /// factor, see [`PoseSmoother`] (errors outside (0, 1]).
    pub fn new(
        mask: Option<&'m Mask>,
        bbox: Option<BBox>,
        track: bool,
        smooth: Option<f64>,
    ) -> Result<Sequence<'m>, InferError> {
        let source = match (mask, bbox) {
            (Some(m), _) => Source::Mask(
                m,
                m.bbox_in_frame(m.width as u32, m.height as u32)
                    .map(|(b, _)| b),
            ),
            (None, Some(b)) => Source::BBox(b),
            (None, None) => Source::Locate(track.then(BoxTracker::new)),
        };
        Ok(Sequence {
            source,
            smoother: smooth.map(PoseSmoother::new).transpose()?,
        })
    }

    /// Whether the frames need the locator (to load it before the first).
    pub fn uses_locator(&self) -> bool {
        matches!(self.source, Source::Locate(_))
    }

    /// Where the frames' crops come from when not tracked.
    pub fn source(&self) -> BoxFrom {
        match self.source {
            Source::Mask(..) => BoxFrom::Mask,
            Source::BBox(_) => BoxFrom::BBox,
            Source::Locate(_) => BoxFrom::Locator,
        }
    }

    /// Estimate the next frame. A frame that is bad input (an error) loses the track; the caller
    /// decides whether the sequence goes on.
    pub fn estimate(
        &mut self,
        estimator: &mut Estimator,
        frame: &RgbImage,
        patient: &Patient,
        camera: &Intrinsics,
    ) -> Result<SequenceFrame, InferError> {
        let (hint, bbox_from) = match &mut self.source {
            Source::Mask(m, Some(b)) => (Hint::MaskWithBBox(m, *b), BoxFrom::Mask),
            Source::Mask(m, None) => (Hint::Mask(m), BoxFrom::Mask),
            Source::BBox(b) => (Hint::BBox(*b), BoxFrom::BBox),
            Source::Locate(tracker) => match tracker.as_mut().and_then(BoxTracker::next_box) {
                Some(b) => (Hint::BBox(b), BoxFrom::Track),
                None => (Hint::Locate, BoxFrom::Locator),
            },
        };
        // With smoothing the pose shown is the smoothed one: the trust decision is made there.
        let estimated = match &self.smoother {
            Some(_) => estimator.estimate_undecided(frame, patient, camera, hint),
            None => estimator.estimate(frame, patient, camera, hint),
        };
        let mut estimate = match estimated {
            Ok(e) => e,
            Err(e) => {
                self.skip();
                return Err(e);
            }
        };
        if let Source::Locate(Some(tracker)) = &mut self.source {
            tracker.record(Some(&estimate));
        }
        let smoothed = match (&mut self.smoother, &estimate.outcome) {
            (Some(s), Ok(r)) => Some(s.update(&r.pose)),
            _ => None,
        };
        if let Some(pose) = &smoothed {
            estimate.trust = estimator.trust_at(&estimate, patient, camera, hint, pose)?;
        }
        Ok(SequenceFrame {
            estimate,
            bbox_from,
            smoothed,
        })
    }

    /// A frame that could not be read: the track is lost, the smoothing keeps its state.
    pub fn skip(&mut self) {
        if let Source::Locate(Some(tracker)) = &mut self.source {
            tracker.record(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn found(visible: BBox) -> FrameEstimate {
        FrameEstimate {
            visible_bbox: Some(visible),
            outcome: Ok(incusreg_pnp::PnpResult {
                pose: Pose::identity(),
                inliers: Vec::new(),
                inlier_count: 0,
                inlier_ratio: 0.0,
                rmse_px: 0.0,
                std_rot_deg: 0.0,
                std_t_mm: [0.0; 3],
                std_centroid_mm: [0.0; 3],
                covariance: nalgebra::Matrix6::zeros(),
                iterations: 0,
                lm_iterations: 0,
                mirror_chosen: false,
            }),
            ..FrameEstimate::empty()
        }
    }

    #[test]
    fn the_tracker_reuses_the_last_box_then_lets_the_locator_run_again() {
        let b = BBox::new(10.0, 20.0, 30.0, 40.0).unwrap();
        let mut t = BoxTracker::new();
        // No box yet: the locator.
        assert_eq!(t.next_box(), None);
        t.record(Some(&found(b)));
        for _ in 0..BoxTracker::REFRESH {
            assert_eq!(t.next_box(), Some(b));
            t.record(Some(&found(b)));
        }
        // The refresh: the locator once, then the track again.
        assert_eq!(t.next_box(), None);
        t.record(Some(&found(b)));
        assert_eq!(t.next_box(), Some(b));
        // A frame without a pose, or unreadable, loses the track.
        t.record(Some(&FrameEstimate::empty()));
        assert_eq!(t.next_box(), None);
        t.record(Some(&found(b)));
        t.record(None);
        assert_eq!(t.next_box(), None);
    }
}
