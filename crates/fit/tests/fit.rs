//! The fit on generated CT-like segmentations (voxelised, re-meshed, noisy, stray voxels, an
//! arbitrary CT frame, mirrored): leave one case out on the shared data, and the same fit from
//! any start.

mod support;

use incusreg_fit::synthetic::{
    ScanOptions, random_ct_frame, simulate_segmentation, transform_mesh,
};
use incusreg_fit::{FitOptions, Side, Template, fit_atlas};
use support::*;

/// Case 6088 re-segmented at 0.3 mm and mirrored (a left ear now), fitted with the template made
/// from the other two cases: within the 0.3 mm on average, and closer to the case's own
/// atlas-topology mesh than the similarity ICP + closest-point baseline of the same run.
#[test]
fn leave_one_case_out_fit_beats_the_similarity_baseline() {
    let Some(dir) = shared() else {
        eprintln!("skipped: the shared ossicles data (../shared/data/ossicles) is not present");
        return;
    };
    let truth = case_mesh(&dir, "6088");
    let template = loo_template(&dir, "6088");
    let g = generate(&truth, 0.3, seed("6088", 0.3, true), true);
    let fit = fit_atlas(&g.patient, &template, &FitOptions::default(), &mut |_| {}).unwrap();
    assert_eq!(fit.mesh.triangles, truth.triangles);
    assert_eq!(fit.report.alignment.side, Side::Left);
    assert_eq!(fit.report.folds, 0);
    let truth_ct = g.frame.apply_all(&truth.vertices);
    let (mean, p95) = vertex_error(&fit.mesh.vertices, &truth_ct);
    let base = closest_point_baseline(&fit.similarity_mesh, &g.patient);
    let (base_mean, base_p95) = vertex_error(&base, &truth_ct);
    eprintln!("fit {mean:.3}/{p95:.3} mm, baseline {base_mean:.3}/{base_p95:.3} mm");
    assert!(mean < 0.3 && p95 < 0.7, "fit {mean:.3} / {p95:.3} mm");
    assert!(
        mean < 0.9 * base_mean,
        "fit {mean:.3} vs baseline {base_mean:.3} mm"
    );
}

/// The alignment needs no initial guess: the same segmentation in five random CT frames (two
/// mirrored) gives the same fit, brought back to one frame, within 0.02 mm per vertex on average.
#[test]
fn the_same_fit_from_any_ct_frame() {
    let template = Template::builtin();
    let seg = simulate_segmentation(&template.mesh, &ScanOptions::at(0.3, 7));
    let mut fits: Vec<Vec<[f64; 3]>> = Vec::new();
    for s in 0..5u64 {
        let mirror = s % 2 == 1;
        let frame = random_ct_frame(100 + s, mirror);
        let patient = transform_mesh(&seg, &frame);
        let fit = fit_atlas(&patient, &template, &FitOptions::default(), &mut |_| {}).unwrap();
        let expected = if mirror { Side::Left } else { Side::Right };
        assert_eq!(fit.report.alignment.side, expected, "start {s}");
        fits.push(frame.inverse().apply_all(&fit.mesh.vertices));
    }
    for (s, f) in fits.iter().enumerate().skip(1) {
        let (mean, _) = vertex_error(f, &fits[0]);
        assert!(mean <= 0.02, "start {s}: {mean:.4} mm from start 0");
    }
}

/// An ossicles chain given in metres is refused with the hint, not fitted at a thousandth size.
#[test]
fn metres_are_refused_with_the_scale_hint() {
    let template = Template::builtin();
    let metres = incusreg_mesh::Mesh {
        vertices: template
            .mesh
            .vertices
            .iter()
            .map(|p| p.map(|x| x / 1000.0))
            .collect(),
        ..template.mesh.clone()
    };
    let e = fit_atlas(&metres, &template, &FitOptions::default(), &mut |_| {}).unwrap_err();
    assert!(e.is_input());
    assert!(e.to_string().contains("--scale 1000"), "{e}");
}
