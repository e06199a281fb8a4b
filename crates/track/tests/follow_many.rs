//! The tracker's settings compared on more than one sequence: each shared case's re-views under two
//! camera motions (roll 0.3°/frame with a slow pan; roll −0.2°/frame with a pan of 0.02°/frame), 20
//! frames each, acquired from the first frame's hand mask, with the built-in model (trained on the
//! three cases: these figures judge the following, against the truth's motion, not the network).
//! The follow test (`tests/follow.rs`) is one of these sequences and moves by a degree on a change
//! in the last digits; a choice of settings is read off all six. A measurement: `#[ignore]`d
//! (minutes); `cargo test --release -p incusreg-track --test follow_many -- --ignored --nocapture`.

mod common;

use common::{
    Motion, case, estimator, frame, median, motion_error_deg, path_error_px, serial_before,
    skip_reason,
};
use incusreg_infer::region::ContourSource;
use incusreg_infer::{EstimatorSettings, Hint, SessionOptions};
use incusreg_track::{Start, TrackState, Tracker, TrackerOptions};

const FRAMES: usize = 20;

#[test]
#[ignore = "a measurement (minutes): run with --ignored --nocapture"]
fn tracker_settings_on_six_re_view_sequences() {
    if let Some(why) = skip_reason() {
        eprintln!("skipping: {why}");
        return;
    }
    let settings = EstimatorSettings::default();
    let with = |refine: bool, contour: ContourSource| {
        let mut o =
            TrackerOptions::from_settings(&settings, SessionOptions::default(), Some(refine), true)
                .unwrap();
        if let Some(r) = o.region.as_mut() {
            r.joint.term.contour = contour;
        }
        serial_before(&o)
    };
    let default =
        TrackerOptions::from_settings(&settings, SessionOptions::default(), None, true).unwrap();
    let beside_only = {
        // Only the network beside the region term's first six iterations (and RANSAC's cap).
        let mut o = serial_before(&default);
        if let Some(r) = o.region.as_mut() {
            r.unanchored_iterations = 6;
        }
        o.follow.pnp.max_iterations = default.follow.pnp.max_iterations;
        o
    };
    let edges = ContourSource::MeshEdges {
        visibility_downscale: 4,
    };
    let configs = [
        (
            "the default (the region term beside the network, its contour found once)",
            None,
        ),
        (
            "the default before (mesh edges, the joint refinement after the network)",
            Some(serial_before(&default)),
        ),
        (
            "the network beside the region term, its contour found at each scale and to learn from",
            Some(beside_only),
        ),
        (
            "rendered contour after the fast refinement (the default before 2026-12-21)",
            Some(with(true, ContourSource::Rendered)),
        ),
        (
            "mesh-edge contour after the fast refinement",
            Some(with(true, edges)),
        ),
    ];
    let motions = [
        Motion::FOLLOW,
        Motion {
            roll_deg: -0.2,
            pan_deg: 0.02,
            cut_at: None,
            cut_deg: 0.0,
        },
    ];
    let median = |v: Vec<f64>| if v.is_empty() { f64::NAN } else { median(v) };
    for (name, options) in configs {
        let (mut all_rot, mut all_path, mut all_ms) = (Vec::new(), Vec::new(), Vec::new());
        let mut lines = Vec::new();
        for id in ["5997", "6088", "6742"] {
            let case = case(id);
            let (mut est, patient, default) = estimator(&case);
            let options = options.clone().unwrap_or(default);
            let centroid = case.centroid();
            for (m, motion) in motions.iter().enumerate() {
                let first = frame(&case, motion, 0);
                let mut tracker = Tracker::new(Start::Mask(first.mask.clone()), options.clone());
                let (mut rot, mut path, mut anchor) = (Vec::new(), Vec::new(), None);
                let (mut tracked, mut reacquired, mut lost) = (0, 0, 0);
                for i in 0..FRAMES {
                    let f = frame(&case, motion, i);
                    let hint = f.mask_bbox.map(Hint::BBox);
                    let out = tracker
                        .update_hinted(&mut est, &f.image, &patient, &case.k, hint)
                        .unwrap();
                    match out.state {
                        TrackState::Tracked => {
                            tracked += 1;
                            all_ms.push(out.estimate.timings.total);
                        }
                        TrackState::Reacquired => reacquired += 1,
                        TrackState::Lost => lost += 1,
                        TrackState::Acquired => {}
                    }
                    let Some(pose) = out.pose else { continue };
                    let (a, t) = *anchor.get_or_insert((pose, f.truth));
                    if i > 0 {
                        rot.push(motion_error_deg(&a, &pose, &t, &f.truth));
                        path.push(path_error_px(&case.k, &centroid, &a, &pose, &t, &f.truth));
                    }
                }
                lines.push(format!(
                    "  {id} motion {m}: {tracked} tracked, {reacquired} re-acquired, {lost} lost; \
                     motion error median {:.2}° (last 5 frames {:.2}°), path error median {:.1} px",
                    median(rot.clone()),
                    median(rot[rot.len().saturating_sub(5)..].to_vec()),
                    median(path.clone())
                ));
                all_rot.extend(rot);
                all_path.extend(path);
            }
        }
        eprintln!(
            "{name}: motion error median {:.2}°, path error median {:.1} px over the six sequences' \
             frames; {:.0} ms a tracked frame (median)",
            median(all_rot),
            median(all_path),
            median(all_ms)
        );
        for l in lines {
            eprintln!("{l}");
        }
    }
}
