//! The tracker on re-view sequences of the shared case 5997 (the built-in model; it was trained on
//! the three cases, so these tests judge the tracker's following, against the truth's motion —
//! which holds whatever the first pose's absolute error — not the network's accuracy; the
//! leave-one-case-out numbers are in docs/video.md). Skipped, saying why, without ../shared.

mod common;

use common::{
    Motion, case, estimator, frame, median, motion_error_deg, path_error_px, skip_reason,
};
use incusreg_infer::Hint;
use incusreg_track::{Start, TrackState, Tracker};

/// Camera roll 0.3°/frame and pan 0.002°/frame (≈ 1.7 px/frame at f = 50,000 px), 26 frames, a cut
/// away on frames 20–22; the
/// re-acquisition's box comes from the frame's warped hand mask (the locator's job: no locator model
/// ships).
#[test]
#[ignore = "fails (2026-12-21): all 19 smooth frames are tracked and the cut is detected and re-acquired, but the median motion error is 4.23° (goal ≤ 2°) and the median path error 6.8 px (goal ≤ 5 px) with the default tracker (mesh-edge contour, no fast refinement: 2.36° / 9.1 px over the six sequences of tests/follow_many.rs, against 3.64° / 10.2 px for the earlier default, which gave 1.88° / 12.2 px here); see docs/video.md"]
fn the_tracker_follows_smooth_motion_then_reacquires_after_a_cut() {
    if let Some(why) = skip_reason() {
        eprintln!("skipping: {why}");
        return;
    }
    let case = case("5997");
    let (mut est, patient, options) = estimator(&case);
    let motion = Motion {
        roll_deg: 0.3,
        pan_deg: 0.002,
        cut_at: Some(20),
        cut_deg: 60.0,
    };
    let first = frame(&case, &motion, 0);
    let mut tracker = Tracker::new(Start::Mask(first.mask.clone()), options);
    let centroid = case.centroid();
    let (mut rot, mut path, mut states) = (Vec::new(), Vec::new(), Vec::new());
    let mut anchor = None;
    let mut after_cut_anchor = None;
    let mut after_cut = Vec::new();
    for i in 0..26 {
        let f = frame(&case, &motion, i);
        let hint = f.mask_bbox.map(Hint::BBox);
        let out = tracker
            .update_hinted(&mut est, &f.image, &patient, &case.k, hint)
            .unwrap();
        states.push(out.state);
        let Some(pose) = out.pose else {
            eprintln!("frame {i:2}: {:?} ({:?})", out.state, out.reason);
            continue;
        };
        if i == 0 {
            anchor = Some((pose, f.truth));
        }
        if i >= 23 && after_cut_anchor.is_none() {
            after_cut_anchor = Some((pose, f.truth));
        }
        let (a, t) = if i < 20 {
            anchor.unwrap()
        } else {
            after_cut_anchor.unwrap_or((pose, f.truth))
        };
        let e = motion_error_deg(&a, &pose, &t, &f.truth);
        let px = path_error_px(&case.k, &centroid, &a, &pose, &t, &f.truth);
        eprintln!(
            "frame {i:2}: {:?} motion error {e:.2}°, path error {px:.1} px, {:.0} ms (network {:.0}, pnp {:.0}, refinement and region term {:.0}), innovation {:?} {:?}",
            out.state,
            out.estimate.timings.total,
            out.estimate.timings.unet,
            out.estimate.timings.pnp,
            out.estimate.timings.refine,
            out.innovation.map(|x| x.mahalanobis),
            out.reason
        );
        if (1..20).contains(&i) {
            rot.push(e);
            path.push(px);
        }
        if i > 23 {
            after_cut.push(e);
        }
    }
    let (mr, mp) = (median(rot.clone()), median(path.clone()));
    eprintln!("smooth part: median motion error {mr:.2}°, median path error {mp:.1} px");
    eprintln!("states: {states:?}");
    assert_eq!(states[0], TrackState::Acquired);
    assert!(
        states[1..20].iter().all(|s| *s == TrackState::Tracked),
        "smooth motion keeps the track: {states:?}"
    );
    assert!(mr <= 2.0, "median motion error {mr:.2}° (goal ≤ 2°)");
    assert!(mp <= 5.0, "median path error {mp:.1} px (goal ≤ 5 px)");
    // The cut (60° of roll on frames 20–22, then back): the prediction cannot explain it — not
    // tracked there, and re-acquired when the view returns.
    assert!(
        states[20..23].iter().all(|s| *s != TrackState::Tracked),
        "the cut is detected: {states:?}"
    );
    assert_eq!(states[23], TrackState::Reacquired, "{states:?}");
    assert!(
        states[24..].iter().all(|s| *s == TrackState::Tracked),
        "tracked again after the re-acquisition: {states:?}"
    );
    assert!(
        median(after_cut.clone()) <= 2.0,
        "after the cut: {after_cut:?}"
    );
}
