//! [`Tracker`]: acquire, follow, decide lost, re-acquire — one frame per [`Tracker::update`].
//!
//! Acquisition runs the pose pipeline in its accuracy mode on the start's hint (a box, a mask, or
//! the locator). A tracked frame is: predict (the filter's constant velocity), crop the network's
//! input around the predicted incus (`window`), one network run, robust PnP and the fit seeded by
//! the prediction (`seeded`), the fast refinement among them and the prediction when it is on;
//! beside all that, on the calling thread while the network runs on another, the region term's
//! first iterations from the prediction (`region`), whose last iterations then join the
//! network's pose; then the loss decision (`lost`) and the filter's update. The tracker keeps the
//! filter's state, the last box and the region term's histograms only: its memory does not grow
//! with the video.

use std::time::Instant;

use image::RgbImage;
use incusreg_infer::{
    BBox, Estimator, EstimatorOptions, FrameEstimate, Hint, InferError, Mask, Patient,
};
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Matrix6, Point3, Vector3};

use crate::filter::{FilterOptions, Innovation, Measurement, PoseFilter};
use crate::frame::{TrackState, TrackedFrame};
use crate::lost::lost_reason;
use crate::options::{Reacquire, TrackerOptions};
use crate::region::TrackRegion;
use crate::seeded::{KEEP_FRACTION, seeded_pnp};
use crate::window::{clip_to_frame, predicted_box, projected_box};

/// How the track starts on the first frame.
#[derive(Debug, Clone)]
pub enum Start {
    /// The locator finds the incus.
    Locate,
    /// The incus box in the first frame.
    BBox(BBox),
    /// A mask of the visible incus in the first frame.
    Mask(Mask),
    /// The pose in the first frame: followed from there, no acquisition.
    Pose(Pose),
}

impl Start {
    /// The start of a user's choices: the incus box, a mask, the pose in the first frame, or
    /// (none given) the locator. More than one is bad input.
    pub fn from_choices(
        bbox: Option<BBox>,
        mask: Option<Mask>,
        pose: Option<Pose>,
    ) -> Result<Start, InferError> {
        match (bbox, mask, pose) {
            (Some(b), None, None) => Ok(Start::BBox(b)),
            (None, Some(m), None) => Ok(Start::Mask(m)),
            (None, None, Some(p)) => Ok(Start::Pose(p)),
            (None, None, None) => Ok(Start::Locate),
            _ => Err(InferError::InvalidInput(
                "the track starts from one of a box, a mask or an initial pose, not several".into(),
            )),
        }
    }

    /// Errors unless the start can begin a track on the patient's mesh (`vertices`, CT frame): a
    /// start pose must put the whole mesh in front of the camera. Checked before the first frame
    /// (the camera's size is not needed), so a command can name the file the pose came from.
    pub fn check(&self, vertices: &[[f64; 3]]) -> Result<(), InferError> {
        let Start::Pose(pose) = self else {
            return Ok(());
        };
        let behind = vertices
            .iter()
            .filter(|v| {
                let z = pose.transform(&Point3::new(v[0], v[1], v[2])).z;
                z <= 0.0 || z.is_nan()
            })
            .count();
        if behind > 0 {
            return Err(InferError::InvalidInput(format!(
                "the initial pose puts {behind} of the mesh's {} vertices behind the camera \
                 (camera-frame z ≤ 0 mm; the pose is camera-from-CT, x right, y down, z forward)",
                vertices.len()
            )));
        }
        Ok(())
    }

    /// Whether the start gives a crop of its own (a box or a mask) to re-acquire from.
    fn has_crop(&self) -> bool {
        matches!(self, Start::BBox(_) | Start::Mask(_))
    }
}

/// The state of a track that holds.
#[derive(Debug, Clone)]
struct Track {
    filter: PoseFilter,
    /// The filtered pose and the visible box of the last frame taken.
    last_pose: Pose,
    last_box: BBox,
    /// Visible crop pixels at acquisition (0: started from a pose, not yet seen).
    visible_at_acquisition: usize,
    /// The region term's colour histograms of this track (with `TrackerOptions::region`).
    region: Option<TrackRegion>,
}

/// Follows the incus through a sequence of frames.
#[derive(Debug, Clone)]
pub struct Tracker {
    options: TrackerOptions,
    start: Start,
    track: Option<Track>,
    /// Whether a track has been acquired before (a later acquisition is a re-acquisition).
    acquired_once: bool,
}

impl Tracker {
    pub fn new(start: Start, options: TrackerOptions) -> Tracker {
        Tracker {
            options,
            start,
            track: None,
            acquired_once: false,
        }
    }

    /// The tracker on `estimator`'s networks, as `incusreg track` and the Python `Tracker` build
    /// it: the locator is loaded now when the track needs it (to fail before the sequence
    /// starts); without one (none built in, none given) a start from a box or a mask re-acquires
    /// from it after a loss, and any other start is refused with the locator's error.
    pub fn with_estimator(
        start: Start,
        options: TrackerOptions,
        estimator: &mut Estimator,
    ) -> Result<Tracker, InferError> {
        let mut tracker = Tracker::new(start, options);
        if tracker.uses_locator() {
            match estimator.load_locator() {
                Ok(()) => {}
                Err(InferError::MissingBuiltin { .. }) if tracker.start.has_crop() => {
                    tracker.options.reacquire = Reacquire::Start;
                }
                Err(e) => return Err(e),
            }
        }
        Ok(tracker)
    }

    pub fn options(&self) -> &TrackerOptions {
        &self.options
    }

    /// Whether re-acquisitions (and the first acquisition) need the locator.
    pub fn uses_locator(&self) -> bool {
        matches!(self.start, Start::Locate | Start::Pose(_))
            || self.options.reacquire == Reacquire::Locator
    }

    /// Start over: the next frame is the first of a new sequence (acquired from the start).
    pub fn reset(&mut self) {
        self.track = None;
        self.acquired_once = false;
    }

    /// Whether a track holds (the next frame is followed, not acquired).
    pub fn holds(&self) -> bool {
        self.track.is_some()
    }

    /// The next frame. Errors are bad input (a frame of another size than the camera's) or
    /// run-time failures of the networks; a frame where the incus is lost is an `Ok`.
    pub fn update(
        &mut self,
        estimator: &mut Estimator,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
    ) -> Result<TrackedFrame, InferError> {
        self.update_hinted(estimator, frame, patient, k, None)
    }

    /// [`Tracker::update`] where an acquisition on this frame (if one is needed) crops from
    /// `acquire_hint` instead of the start's or the locator (another detector's box).
    pub fn update_hinted(
        &mut self,
        estimator: &mut Estimator,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        acquire_hint: Option<Hint<'_>>,
    ) -> Result<TrackedFrame, InferError> {
        // The estimator checks the frame too, but a frame whose predicted incus leaves it never
        // reaches the estimator.
        let (fw, fh) = frame.dimensions();
        if (fw, fh) != (k.width, k.height) {
            return Err(InferError::InvalidInput(format!(
                "the frame is {fw}×{fh} but the camera is for {}×{}",
                k.width, k.height
            )));
        }
        let mut why_lost = None;
        if self.track.is_none()
            && !self.acquired_once
            && let Start::Pose(pose) = self.start
        {
            // A start pose that puts the incus outside this frame is a loss on the frame (the
            // acquisition below looks for it), like a prediction that leaves the frame.
            match self.track_from_pose(patient, k, &pose)? {
                Some(track) => self.track = Some(track),
                None => why_lost = Some(outside_reason(k)),
            }
        }
        if let Some(track) = self.track.take() {
            let t = Instant::now();
            let (mut est, reason, innovation, track) =
                self.follow(estimator, frame, patient, k, track)?;
            est.timings.total = t.elapsed().as_secs_f64() * 1e3;
            match reason {
                None => {
                    let track = track.expect("a holding track");
                    let state = if self.acquired_once {
                        TrackState::Tracked
                    } else {
                        TrackState::Acquired
                    };
                    self.acquired_once = true;
                    let frame = TrackedFrame {
                        pose: Some(track.last_pose),
                        rotation_std_deg: Some(track.filter.rotation_std_deg()),
                        estimate: est,
                        state,
                        reason: None,
                        innovation,
                        bbox_from: "track",
                    };
                    self.track = Some(track);
                    return Ok(frame);
                }
                Some(r) => why_lost = Some(r),
            }
        }
        let first = !self.acquired_once;
        // The start's box or mask on the first frame (and on re-acquisitions when told so), else
        // the hint given with the frame, else the locator.
        let use_start = first || self.options.reacquire == Reacquire::Start;
        let (hint, bbox_from) = match (use_start, &self.start, acquire_hint) {
            (true, Start::BBox(b), _) => (Hint::BBox(*b), "bbox"),
            (true, Start::Mask(m), _) => (Hint::Mask(m), "mask"),
            (_, _, Some(h)) => (h, "hint"),
            _ => (Hint::Locate, "locator"),
        };
        let est = self.acquire(estimator, frame, patient, k, hint)?;
        let reason = lost_reason(&self.options.lost, &est, est.mask_pixels, None, None);
        let track = match (&reason, &est.outcome, est.visible_bbox) {
            (None, Ok(r), Some(b)) => {
                let anchor = inlier_centroid(&est);
                let m = Measurement {
                    pose: r.pose,
                    covariance: r.covariance,
                };
                let filter = PoseFilter::new(anchor, &m, self.options.filter);
                let pose = filter.pose();
                Some(Track {
                    last_pose: pose,
                    filter,
                    last_box: b,
                    visible_at_acquisition: est.mask_pixels,
                    region: self.region_learnt_at(frame, patient, k, &pose)?,
                })
            }
            _ => None,
        };
        let frame = match track {
            Some(track) => {
                let state = if self.acquired_once {
                    TrackState::Reacquired
                } else {
                    TrackState::Acquired
                };
                self.acquired_once = true;
                let f = TrackedFrame {
                    pose: Some(track.last_pose),
                    rotation_std_deg: Some(track.filter.rotation_std_deg()),
                    estimate: est,
                    state,
                    reason: why_lost,
                    innovation: None,
                    bbox_from,
                };
                self.track = Some(track);
                f
            }
            None => {
                let reason = match (why_lost, reason) {
                    (Some(w), Some(r)) => format!("{w}; re-acquisition failed: {r}"),
                    (Some(w), None) => format!("{w}; re-acquisition found no visible incus"),
                    (None, Some(r)) => r,
                    (None, None) => "the acquisition found no visible incus".into(),
                };
                // The acquisition's pose may pass the trust checks and still fail the track's
                // (too few inliers to follow): a frame without a track has no trusted pose.
                let mut est = est;
                if est.trust.trusted {
                    est.trust.refuse(format!("no track: {reason}"));
                }
                TrackedFrame {
                    pose: None,
                    rotation_std_deg: None,
                    reason: Some(reason),
                    estimate: est,
                    state: TrackState::Lost,
                    innovation: None,
                    bbox_from,
                }
            }
        };
        Ok(frame)
    }

    /// A frame that could not be read: the track is let go (the motion since is unknown).
    pub fn skip(&mut self) {
        self.track = None;
    }

    /// The track of a start pose, `None` when the pose puts the mesh outside the frame.
    fn track_from_pose(
        &self,
        patient: &Patient,
        k: &Intrinsics,
        pose: &Pose,
    ) -> Result<Option<Track>, InferError> {
        let Some(last_box) = start_window(k, &patient.vertices, pose)? else {
            return Ok(None);
        };
        let n = patient.vertices.len().max(1) as f64;
        let c = patient
            .vertices
            .iter()
            .fold(Vector3::zeros(), |s, v| s + Vector3::new(v[0], v[1], v[2]))
            / n;
        // The pose given is as uncertain as the floors allow (no fit states its covariance).
        let m = Measurement {
            pose: *pose,
            covariance: Matrix6::zeros(),
        };
        let filter = PoseFilter::new(Point3::from(c), &m, self.options.filter);
        Ok(Some(Track {
            last_pose: *pose,
            filter,
            last_box,
            visible_at_acquisition: 0,
            // Learnt on the first frame followed, at its prediction.
            region: self
                .options
                .region
                .as_ref()
                .map(TrackRegion::new)
                .transpose()?,
        }))
    }

    /// A new track's region term with its histograms learnt from `frame` at `pose` (`None`
    /// without `TrackerOptions::region`).
    fn region_learnt_at(
        &self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        pose: &Pose,
    ) -> Result<Option<TrackRegion>, InferError> {
        let Some(settings) = &self.options.region else {
            return Ok(None);
        };
        let mut region = TrackRegion::new(settings)?;
        region.learn(frame, patient, k, pose)?;
        Ok(Some(region))
    }

    fn acquire(
        &self,
        estimator: &mut Estimator,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        hint: Hint<'_>,
    ) -> Result<FrameEstimate, InferError> {
        with_options(estimator, &self.options.acquire, |e| {
            e.estimate(frame, patient, k, hint)
        })
    }

    /// Follow the track into `frame`: the estimate, why the track is lost (or `None`), the
    /// innovation, and the track when it holds.
    #[allow(clippy::type_complexity)]
    fn follow(
        &self,
        estimator: &mut Estimator,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        mut track: Track,
    ) -> Result<
        (
            FrameEstimate,
            Option<String>,
            Option<Innovation>,
            Option<Track>,
        ),
        InferError,
    > {
        let predicted = track.filter.predict();
        let anchor = track.filter.reference();
        let (fw, fh) = frame.dimensions();
        // Clipped: the last box grown by an approach, or moved towards an edge, spills past the
        // frame, and the estimator takes only a box inside it.
        let window = predicted_box(k, &track.last_box, &track.last_pose, &predicted, &anchor)
            .and_then(|b| clip_to_frame(&b, fw, fh));
        let Some(window) = window else {
            let reason = "the predicted incus leaves the frame";
            return Ok((no_estimate(reason), Some(reason.into()), None, None));
        };
        let reference = anchor.coords;
        if let Some(region) = track.region.as_mut()
            && !region.is_learnt()
        {
            region.learn(frame, patient, k, &predicted)?;
        }
        // The network and the region term's first iterations from the prediction run side by
        // side (the network on another thread); the region term's last iterations then join the
        // network's pose.
        let (est, run, region_ms) = std::thread::scope(|scope| {
            let network = scope
                .spawn(|| self.follow_network(estimator, frame, patient, k, window, &predicted));
            let t = Instant::now();
            let run = track
                .region
                .as_mut()
                .map(|region| region.start(frame, patient, k, &predicted, &reference))
                .transpose();
            let region_ms = t.elapsed().as_secs_f64() * 1e3;
            let est = network
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (est, run, region_ms)
        });
        let (mut est, mut run) = (est?, run?);
        // With the region term the measurement is the joint pose, which the term's lines hold
        // near the prediction even where the view jumped beyond their reach (a cut turning the
        // incus 60° about its ray: the network's pose followed it, the joint one stayed, and the
        // track went on 60° off). The network's own rotation is checked against the prediction
        // too, with a floor that stands for its frame-to-frame disagreement; not its position,
        // whose depth is tens of millimetres off from frame to frame.
        let network_jump = match (&track.region, &est.outcome) {
            (Some(_), Ok(r)) => Some(track.filter.rotation_innovation(
                &Measurement {
                    pose: r.pose,
                    covariance: r.covariance,
                },
                &FilterOptions {
                    min_rotation_std_deg: self.options.lost.network_rotation_std_deg,
                    ..FilterOptions::default()
                },
            )),
            _ => None,
        };
        if let (Some(region), Some(run), Ok(r)) =
            (track.region.as_mut(), run.as_mut(), &mut est.outcome)
        {
            let t = Instant::now();
            if let Some((out, covariance)) = region.join(run, frame, patient, k, r, &reference)? {
                r.pose = out.pose;
                r.covariance = covariance;
            }
            // The region term's own time; most of it passed beside the network's, so the
            // stages add up to more than the frame's total.
            est.timings.refine += region_ms + t.elapsed().as_secs_f64() * 1e3;
        }
        let measurement = est.outcome.as_ref().ok().map(|r| Measurement {
            pose: r.pose,
            covariance: r.covariance,
        });
        let innovation = measurement.as_ref().map(|m| track.filter.innovation(m));
        let reference = if track.visible_at_acquisition == 0 {
            est.mask_pixels
        } else {
            track.visible_at_acquisition
        };
        let reason = lost_reason(
            &self.options.lost,
            &est,
            reference,
            innovation.as_ref(),
            network_jump.as_ref(),
        );
        if reason.is_some() {
            return Ok((est, reason, innovation, None));
        }
        let m = measurement.expect("a pose when the track holds");
        track.filter.update(&m);
        track.last_pose = track.filter.pose();
        track.last_box = est.visible_bbox.unwrap_or(window);
        track.visible_at_acquisition = reference;
        est.trust = estimator.trust_at(&est, patient, k, Hint::BBox(window), &track.last_pose)?;
        if let Some(region) = track.region.as_mut() {
            region.learn_after(frame, patient, k, run.as_ref(), &track.last_pose)?;
        }
        Ok((est, None, innovation, Some(track)))
    }

    /// A tracked frame's network side: the network on the window, robust PnP and the fit seeded
    /// by the prediction, and the fast refinement when the options have it.
    fn follow_network(
        &self,
        estimator: &mut Estimator,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        window: BBox,
        predicted: &Pose,
    ) -> Result<FrameEstimate, InferError> {
        // The trust decision waits for the pose the frame reports (the filtered one).
        let mut est = with_options(estimator, &self.options.follow, |e| {
            e.estimate_undecided(frame, patient, k, Hint::BBox(window))
        })?;
        let t = Instant::now();
        if let (Ok(r), Some(crop)) = (&mut est.outcome, est.crop) {
            let o = &self.options.follow;
            let threshold = o
                .pnp
                .threshold_px
                .max(o.threshold_crop_px * crop.side / crop.size as f64);
            let c = &est.correspondences;
            if let Some(s) = seeded_pnp(&c.object, &c.image, k, predicted, threshold)
                && s.inlier_count as f64 >= KEEP_FRACTION * r.inlier_count as f64
            {
                *r = s;
            }
        }
        est.timings.pnp += t.elapsed().as_secs_f64() * 1e3;
        if let Some(select) = &self.options.refine {
            let t = Instant::now();
            if estimator.refine_seeded(frame, patient, k, &mut est, &[*predicted], select)? {
                est.timings.refine = t.elapsed().as_secs_f64() * 1e3;
            }
        }
        Ok(est)
    }
}

/// Run `f` with the estimator's options set to `options`, then put its own back (whatever `f`
/// returned).
fn with_options<T>(
    estimator: &mut Estimator,
    options: &EstimatorOptions,
    f: impl FnOnce(&mut Estimator) -> Result<T, InferError>,
) -> Result<T, InferError> {
    let own = estimator.swap_options(options.clone())?;
    let out = f(estimator);
    estimator.swap_options(own)?;
    out
}

/// The centroid of the PnP inliers' mesh points (the visible incus), else of all correspondences.
fn inlier_centroid(est: &FrameEstimate) -> Point3<f64> {
    let c = &est.correspondences;
    let inliers = est
        .outcome
        .as_ref()
        .map(|r| r.inliers.clone())
        .unwrap_or_default();
    let (mut sum, mut n) = (Vector3::zeros(), 0usize);
    for (i, p) in c.object.iter().enumerate() {
        if inliers.get(i).copied().unwrap_or(true) {
            sum += p.coords;
            n += 1;
        }
    }
    Point3::from(sum / n.max(1) as f64)
}

/// The first window of a track started from `pose`: the mesh's projected box clipped to the
/// frame, `None` when it misses the frame (a loss, [`outside_reason`]). Errors when the pose is
/// not a start ([`Start::check`]) or projects the mesh to a box of no area.
fn start_window(
    k: &Intrinsics,
    vertices: &[[f64; 3]],
    pose: &Pose,
) -> Result<Option<BBox>, InferError> {
    Start::Pose(*pose).check(vertices)?;
    // In front of the camera (checked above), the box fails only for an empty projection.
    let whole = projected_box(k, vertices, pose).ok_or_else(|| {
        InferError::InvalidInput("the initial pose projects the mesh to a box of no area".into())
    })?;
    Ok(clip_to_frame(&whole, k.width, k.height))
}

/// Why a frame is lost when the start pose puts the incus outside it.
fn outside_reason(k: &Intrinsics) -> String {
    format!(
        "the initial pose puts the incus outside the {}×{} frame",
        k.width, k.height
    )
}

/// A frame the pipeline did not run on.
fn no_estimate(reason: &str) -> FrameEstimate {
    FrameEstimate {
        bbox: None,
        crop: None,
        network_output: Vec::new(),
        mask_pixels: 0,
        visible_bbox: None,
        correspondences: Default::default(),
        outcome: Err(incusreg_infer::NotFound {
            reason: reason.into(),
        }),
        refinement: None,
        region: None,
        located: None,
        timings: Default::default(),
        trust: incusreg_infer::trust::Trust::not_found(reason),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phantom_camera() -> (Intrinsics, Vec<[f64; 3]>) {
        let k = Intrinsics::new(5e4, 5e4, -20.0, 200.0, 400, 300).unwrap();
        (k, incusreg_mesh::shapes::ossicles_phantom().vertices)
    }

    #[test]
    fn a_start_pose_past_the_frame_edge_starts_from_the_part_inside() {
        let (k, vertices) = phantom_camera();
        // The mesh's box is 2.10,-127.28,376.73,404.13: above the frame and taller than it,
        // which every update used to refuse as a bad user bbox.
        let pose = Pose::new(
            nalgebra::Rotation3::identity(),
            Vector3::new(3.7, -0.7, 910.0),
        );
        let whole = crate::window::projected_box(&k, &vertices, &pose).unwrap();
        for (got, want) in [whole.x, whole.y, whole.w, whole.h]
            .into_iter()
            .zip([2.10, -127.28, 376.73, 404.13])
        {
            assert!((got - want).abs() < 0.01, "{whole:?}");
        }
        let b = start_window(&k, &vertices, &pose).unwrap().unwrap();
        b.check_inside(k.width, k.height).unwrap();
        assert_eq!((b.x, b.y, b.w), (whole.x, 0.0, whole.w));
        assert!((b.h - (whole.y + whole.h)).abs() < 1e-9, "{b:?}");
    }

    #[test]
    fn a_start_pose_outside_the_frame_is_a_loss_not_an_error() {
        let (k, vertices) = phantom_camera();
        let pose = Pose::new(
            nalgebra::Rotation3::identity(),
            Vector3::new(3.7, 30.0, 910.0),
        );
        assert_eq!(start_window(&k, &vertices, &pose).unwrap(), None);
        assert_eq!(
            outside_reason(&k),
            "the initial pose puts the incus outside the 400×300 frame"
        );
        // Behind the camera is still bad input.
        let behind = Pose::new(
            nalgebra::Rotation3::identity(),
            Vector3::new(3.7, -0.7, -910.0),
        );
        let e = start_window(&k, &vertices, &behind).unwrap_err();
        assert!(
            e.is_input() && e.to_string().contains("behind the camera"),
            "{e}"
        );
    }

    #[test]
    fn a_start_is_one_of_box_mask_pose_or_the_locator() {
        let b = BBox::new(10.0, 20.0, 30.0, 40.0).unwrap();
        let m = Mask {
            width: 2,
            height: 2,
            data: vec![true, false, false, true],
        };
        let p = Pose::identity();
        assert!(matches!(
            Start::from_choices(None, None, None),
            Ok(Start::Locate)
        ));
        assert!(matches!(Start::from_choices(Some(b), None, None), Ok(Start::BBox(x)) if x == b));
        assert!(matches!(
            Start::from_choices(None, Some(m.clone()), None),
            Ok(Start::Mask(_))
        ));
        assert!(matches!(
            Start::from_choices(None, None, Some(p)),
            Ok(Start::Pose(_))
        ));
        for (b, m, p) in [
            (Some(b), Some(m.clone()), None),
            (Some(b), None, Some(p)),
            (None, Some(m), Some(p)),
        ] {
            let e = Start::from_choices(b, m, p).unwrap_err();
            assert!(e.is_input(), "{e}");
            assert!(e.to_string().contains("not several"), "{e}");
        }
    }
}
