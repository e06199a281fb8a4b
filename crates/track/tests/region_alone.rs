//! The region term alone (no network, no filter) following a re-view sequence of the shared case
//! 5997 (`common`: camera roll 0.3°/frame, pan 0.002°/frame, brightness drift, noise): the
//! histograms learnt on frame 0 at a start pose, each frame refined from the previous frame's
//! pose, the motion R_i R_0ᵀ against the truth's. A diagnostic of what the frame's colours alone
//! carry: `#[ignore]`d; `cargo test --release -p incusreg-track --test region_alone -- --ignored
//! --nocapture`. Skipped, saying why, without ../shared.

mod common;

use common::{Motion, case, frame, median, motion_error_deg, shared};
use incusreg_infer::region::{RegionOptions, RegionTerm};
use nalgebra::Vector3;

#[test]
#[ignore = "a diagnostic measurement: run with --ignored --nocapture"]
fn the_region_term_alone_follows_re_views() {
    if shared().is_none() {
        eprintln!("skipping: the shared ossicles data (../shared/data/ossicles) is not present");
        return;
    }
    let case = case("5997");
    let motion = Motion::FOLLOW;
    let mesh = &case.mesh;
    let centroid = mesh
        .vertices
        .iter()
        .map(|v| Vector3::from(*v))
        .sum::<Vector3<f64>>()
        / mesh.vertices.len() as f64;
    let f0 = frame(&case, &motion, 0);
    let mut term = RegionTerm::new(RegionOptions::default()).unwrap();
    // From the truth: what the term does when its histograms come from the right contour.
    term.learn(
        &f0.image,
        &mesh.vertices,
        &mesh.triangles,
        &case.k,
        &f0.truth,
    )
    .unwrap();
    let mut pose = f0.truth;
    let mut errors = Vec::new();
    for i in 1..20 {
        let f = frame(&case, &motion, i);
        let t = std::time::Instant::now();
        let r = term
            .refine(
                &f.image,
                &mesh.vertices,
                &mesh.triangles,
                &case.k,
                &pose,
                &centroid,
                None,
            )
            .unwrap();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        pose = r.pose;
        term.learn(&f.image, &mesh.vertices, &mesh.triangles, &case.k, &pose)
            .unwrap();
        let e = motion_error_deg(&f0.truth, &pose, &f0.truth, &f.truth);
        let abs = incusreg_pnp::metrics::rotation_error_deg(&pose.rotation, &f.truth.rotation);
        eprintln!(
            "frame {i:2}: motion error {e:.2}°, absolute {abs:.2}°, {} lines, rms {:.2} σ, {ms:.1} ms",
            r.lines, r.rms_sigmas
        );
        errors.push(e);
    }
    eprintln!("median motion error {:.2}°", median(errors));
}

/// The same on a rendered sequence of case 5997 (`incusreg_sequences`, object motion: tilts up to
/// 20°, roll up to 10°, depth ±10 %; 40 frames, 10 still), where the built-in network (trained on
/// real frames) finds no incus: what the term alone does under out-of-plane motion, from the
/// first frame's truth.
#[test]
#[ignore = "a diagnostic measurement: run with --ignored --nocapture"]
fn the_region_term_alone_follows_a_rendered_sequence() {
    let Some(dir) = shared() else {
        eprintln!("skipping: the shared ossicles data (../shared/data/ossicles) is not present");
        return;
    };
    let case = case("5997");
    let mesh = &case.mesh;
    let centroid = mesh
        .vertices
        .iter()
        .map(|v| Vector3::from(*v))
        .sum::<Vector3<f64>>()
        / mesh.vertices.len() as f64;
    let options = incusreg_sequences::RenderedOptions {
        frames: 40,
        still_frames: 10,
        instrument_frames: 0,
        cut_deg: None,
        ..Default::default()
    };
    let scene = incusreg_sequences::Scene::case(&dir.join("cases/5997")).unwrap();
    let sequence = incusreg_sequences::rendered_sequence(scene, options).unwrap();
    let k = *sequence.camera();
    let mut term = RegionTerm::new(RegionOptions::default()).unwrap();
    let (mut first, mut pose) = (None, None);
    let (mut errors, mut times) = (Vec::new(), Vec::new());
    for (i, f) in sequence.enumerate() {
        let (image, truth) = f.unwrap();
        let truth = truth.pose();
        let Some(p0) = first else {
            term.learn(&image, &mesh.vertices, &mesh.triangles, &k, &truth)
                .unwrap();
            first = Some(truth);
            pose = Some(truth);
            continue;
        };
        let t = std::time::Instant::now();
        let r = term
            .refine(
                &image,
                &mesh.vertices,
                &mesh.triangles,
                &k,
                &pose.unwrap(),
                &centroid,
                None,
            )
            .unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
        pose = Some(r.pose);
        term.learn(&image, &mesh.vertices, &mesh.triangles, &k, &r.pose)
            .unwrap();
        let e = motion_error_deg(&p0, &r.pose, &p0, &truth);
        eprintln!("frame {i:2}: motion error {e:.2}°, {} lines", r.lines);
        errors.push(e);
    }
    eprintln!(
        "rendered: median motion error {:.2}°, last 10 frames {:.2}°, median {:.1} ms a refinement",
        median(errors.clone()),
        median(errors[errors.len() - 10..].to_vec()),
        median(times)
    );
}
