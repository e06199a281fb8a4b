//! The tracker on a rendered sequence of the shared case 5997 (`incusreg_sequences`: the case's
//! ossicles, facial nerve and chorda shaded over procedural tissue under object motion — tilts
//! up to 20°, roll up to 10°, depth ±10 % — with the renderer's exact truth), with and without the
//! region term, followed from the first frame's true pose (40 frames: 10 still, then moving; no
//! instrument, no cut; the same generator and motion as `make_sequence render
//! ../shared/data/ossicles/cases/5997 --frames 40 --still-frames 10 --instrument-frames 0
//! --cut-deg 0`), printing the median motion error (R_i R_0ᵀ against the truth's) and the
//! median time of a tracked frame. A measurement, not a pass/fail goal: `#[ignore]`d (several minutes);
//! run with
//! `cargo test --release -p incusreg-track --test rendered -- --ignored --nocapture`.
//! Skipped, saying why, without ../shared.

mod common;

use common::{estimator, median, motion_error_deg, shared, skip_reason};
use incusreg_sequences::{RenderedOptions, Scene, rendered_sequence};
use incusreg_track::{Start, TrackState, Tracker};

const FRAMES: usize = 40;

#[test]
#[ignore = "a measurement (several minutes): run with --ignored --nocapture"]
fn region_term_on_a_rendered_sequence() {
    if let Some(why) = skip_reason() {
        eprintln!("skipping: {why}");
        return;
    }
    let dir = shared().unwrap().join("cases/5997");
    let case = common::case("5997");
    let (mut est, patient, options) = estimator(&case);
    let sequence_options = RenderedOptions {
        frames: FRAMES,
        still_frames: 10,
        instrument_frames: 0,
        cut_deg: None,
        ..RenderedOptions::default()
    };
    let sequence = rendered_sequence(Scene::case(&dir).unwrap(), sequence_options).unwrap();
    let k = *sequence.camera();
    let frames: Vec<_> = sequence.map(|f| f.unwrap()).collect();
    // Without the term, as `--no-region-term` sets it: the fast refinement and the filter's floors
    // for the network's pose.
    let without = incusreg_track::TrackerOptions::from_settings(
        &incusreg_infer::EstimatorSettings::default(),
        incusreg_infer::SessionOptions::default(),
        None,
        false,
    )
    .unwrap();
    for (name, o) in [
        ("without the region term", without),
        ("with the region term", options),
    ] {
        // Followed from the first frame's true pose: the built-in network was trained on real
        // frames and these renders are not (acquisition on them is not what is measured here).
        let start = Start::Pose(frames[0].1.pose());
        let mut tracker = Tracker::new(start, o);
        let (mut errors, mut times, mut states) = (Vec::new(), Vec::new(), Vec::new());
        let mut anchor = None;
        for (i, (image, truth)) in frames.iter().enumerate() {
            let out = tracker.update(&mut est, image, &patient, &k).unwrap();
            states.push(out.state);
            let Some(pose) = out.pose else { continue };
            let truth = truth.pose();
            let (a, t) = *anchor.get_or_insert((pose, truth));
            if out.state == TrackState::Tracked {
                times.push(out.estimate.timings.total);
            }
            if i > 0 {
                errors.push(motion_error_deg(&a, &pose, &t, &truth));
            }
        }
        let tracked = states.iter().filter(|s| **s == TrackState::Tracked).count();
        eprintln!("{name}: states {states:?}");
        let median = |v: Vec<f64>| if v.is_empty() { f64::NAN } else { median(v) };
        eprintln!(
            "{name}: {tracked} of {} frames tracked; motion error median {:.2}°, last 20 frames {:.2}°; median {:.1} ms a tracked frame",
            FRAMES,
            median(errors.clone()),
            median(errors[errors.len().saturating_sub(20)..].to_vec()),
            median(times)
        );
    }
}
