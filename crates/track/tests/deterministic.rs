//! A tracked frame runs the network on another thread beside the region term: the same frames
//! still give the same poses, to the last bit, run after run (the threads share nothing the
//! other writes, and the region term's last iterations wait for the network's pose). Skipped,
//! saying why, without ../shared.

mod common;

use common::{Motion, case, estimator, frame, skip_reason};
use incusreg_infer::Hint;
use incusreg_track::{Start, TrackState, Tracker};

#[test]
fn the_same_frames_give_the_same_poses() {
    if let Some(why) = skip_reason() {
        eprintln!("skipping: {why}");
        return;
    }
    let case = case("5997");
    let (mut est, patient, options) = estimator(&case);
    let motion = Motion::FOLLOW;
    let frames: Vec<_> = (0..6).map(|i| frame(&case, &motion, i)).collect();
    let run = |est: &mut incusreg_infer::Estimator| {
        let mut tracker = Tracker::new(Start::Mask(frames[0].mask.clone()), options.clone());
        frames
            .iter()
            .map(|f| {
                let out = tracker
                    .update_hinted(
                        est,
                        &f.image,
                        &patient,
                        &case.k,
                        f.mask_bbox.map(Hint::BBox),
                    )
                    .unwrap();
                (out.state, out.pose)
            })
            .collect::<Vec<_>>()
    };
    let first = run(&mut est);
    assert!(
        first[1..].iter().all(|(s, _)| *s == TrackState::Tracked),
        "{:?}",
        first.iter().map(|(s, _)| *s).collect::<Vec<_>>()
    );
    assert_eq!(run(&mut est), first);
}
