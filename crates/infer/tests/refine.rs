//! Render-and-compare refinement and hypothesis selection on synthetic renders with a known pose
//! (issue 9's required tests): the render of the mapped mesh stands in for the network's output.

mod refine_common;

use incusreg_infer::hypotheses::{HypothesisSource, mirror_pose};
use incusreg_infer::refine::{RefineOptions, refine_pose};
use incusreg_infer::score::{DepthPrior, Observation, ScoreOptions, Scorer};
use incusreg_infer::select::{Mode, SelectInputs, SelectOptions, refine_from, select_and_refine};
use nalgebra::Vector3;
use refine_common::{
    correspondences, errors, fixture, fixture_inputs, perturb, scorer, scorer_with,
    select_on_fixture,
};

#[test]
fn the_truth_scores_perfectly_and_worse_poses_score_worse() {
    let fx = fixture();
    let obs = Observation::from_network_output(&fx.output, 64, 0.5, None).unwrap();
    assert!(
        obs.count > 300,
        "{}: only {} visible pixels",
        fx.name,
        obs.count
    );
    let mut sc = scorer(&fx, &fx.scene, &obs);
    let s = sc.score(&fx.truth).unwrap();
    assert!(
        s.mask_iou > 0.999 && s.uv_rms < 1e-5 && s.cost < 1e-3,
        "{}: {s:?}",
        fx.name
    );
    let c = fx.scene.region_centroid();
    let mut last = s.cost;
    for deg in [2.0, 5.0, 10.0] {
        let p = perturb(
            &fx.truth,
            &c,
            Vector3::new(1.0, 1.0, 0.0),
            deg,
            Vector3::zeros(),
        );
        let s = sc.score(&p).unwrap();
        assert!(s.cost > last, "{deg}°: cost {} not above {last}", s.cost);
        last = s.cost;
    }
}

/// Tissue hides the right half of the patch (the network sees only the left): at the true pose the
/// render extends beyond the silhouette, which the IoU (β = 1) charges in full and the Tversky index
/// with a lower β less, while a render that misses seen pixels costs the same under every β.
#[test]
fn a_lower_rendered_beyond_weight_forgives_a_render_beyond_the_silhouette() {
    let fx = fixture();
    let hidden = hide_right_half(&fx.output);
    let obs = Observation::from_network_output(&hidden, 64, 0.5, None).unwrap();
    let iou_at = |beta: f64, pose: &incusreg_pnp::Pose| {
        let mut sc = scorer_with(
            &fx,
            &fx.scene,
            &obs,
            ScoreOptions {
                rendered_beyond_weight: beta,
                ..ScoreOptions::default()
            },
        );
        sc.score(pose).unwrap().mask_iou
    };
    let (one, quarter, zero) = (
        iou_at(1.0, &fx.truth),
        iou_at(0.25, &fx.truth),
        iou_at(0.0, &fx.truth),
    );
    assert!(
        one < 0.8 && quarter > one && zero > 0.999,
        "{one} {quarter} {zero}"
    );
    // Shifted 1 mm to the right, the render leaves seen pixels uncovered: β cannot forgive that.
    let c = fx.scene.region_centroid();
    let off = perturb(
        &fx.truth,
        &c,
        Vector3::x(),
        0.0,
        Vector3::new(1.0, 0.0, 0.0),
    );
    assert!(iou_at(0.0, &off) < 0.9, "{}", iou_at(0.0, &off));
}

/// Tissue hides the right half of the patch: the silhouette terms then favour a patch pushed
/// away from the camera (smaller in the image). A measured depth holds it at its distance.
#[test]
fn a_measured_depth_holds_a_partly_hidden_patch_at_its_distance() {
    let fx = fixture();
    let hidden = hide_right_half(&fx.output);
    let obs = Observation::from_network_output(&hidden, 64, 0.5, None).unwrap();
    let (c, z, start) = too_far_start(&fx);
    let refine = |depth: Option<DepthPrior>| {
        let mut sc = scorer_with(
            &fx,
            &fx.scene,
            &obs,
            ScoreOptions {
                depth,
                ..ScoreOptions::default()
            },
        );
        let out = refine_pose(&mut sc, &start, &RefineOptions::default()).unwrap();
        errors(&out.pose, &fx.truth, &c)
    };
    let (rot_free, d_free) = refine(None);
    let (rot_measured, d_measured) = refine(Some(DepthPrior::new(z, 0.05, 1.0).unwrap()));
    eprintln!(
        "{}: without the depth {rot_free:.2}°, Δz {:.2} mm; with it {rot_measured:.2}°, Δz {:.3} mm (z {z:.0})",
        fx.name, d_free.z, d_measured.z
    );
    assert!(d_measured.z.abs() < 0.001 * z, "Δz {} mm", d_measured.z);
    assert!(d_measured.z.abs() < 0.25 * d_free.z.abs());
    assert!(rot_measured < 2.0, "{rot_measured}°");
}

/// A denormal measured depth (5e-324 mm, which `DepthPrior::new` now refuses, built here field by
/// field as the old parser accepted it) overflows the depth term to inf and the refinement's step
/// to NaN; nalgebra's `Rotation3::from_matrix` then iterated forever on the NaN matrix (`pose
/// --refine thorough --depth 5e-324` spun past 40 s). The refinement must end, with a finite pose.
#[test]
fn a_denormal_depth_ends_the_refinement_with_a_finite_pose() {
    let fx = fixture();
    let obs = Observation::from_network_output(&fx.output, 64, 0.5, None).unwrap();
    let (_, _, start) = too_far_start(&fx);
    for depth_mm in [5e-324, 1e-300, 1e308] {
        let depth = DepthPrior {
            depth_mm,
            sigma: 0.1,
            weight: 1.0,
        };
        let mut sc = scorer_with(
            &fx,
            &fx.scene,
            &obs,
            ScoreOptions {
                depth: Some(depth),
                ..ScoreOptions::default()
            },
        );
        let out = refine_pose(&mut sc, &start, &RefineOptions::default()).unwrap();
        assert!(
            out.pose.translation.iter().all(|x| x.is_finite())
                && out.pose.rotation.matrix().iter().all(|x| x.is_finite()),
            "depth {depth_mm:e}: {:?}",
            out.pose
        );
    }
    assert!(DepthPrior::new(5e-324, 0.1, 1.0).is_err());
    assert_eq!(
        "99999999999999999999"
            .parse::<DepthPrior>()
            .unwrap_err()
            .to_string(),
        "depth 1e20: expected a distance in [1, 10000] mm"
    );
}

/// Tissue hides the right half of the patch, and the network also gives the amodal silhouette
/// (the whole mapped region): compared with it, the silhouette terms no longer favour a patch
/// shrunk by distance, and the refinement returns to the truth without a measured depth.
#[test]
fn an_amodal_silhouette_holds_a_partly_hidden_patch_at_its_distance() {
    let fx = fixture();
    let plane = 64 * 64;
    let mut output = hide_right_half(&fx.output);
    output.extend_from_slice(&fx.output[..plane]);
    let obs = Observation::from_network_output(&output, 64, 0.5, None).unwrap();
    assert!(
        obs.amodal.is_some() && obs.count < fx.output[..plane].iter().filter(|&&p| p > 0.5).count()
    );
    let (c, z, start) = too_far_start(&fx);
    let refine = |amodal: bool| {
        let mut sc = scorer_with(
            &fx,
            &fx.scene,
            &obs,
            ScoreOptions {
                amodal,
                ..ScoreOptions::default()
            },
        );
        let at_truth = sc.score(&fx.truth).unwrap();
        let out = refine_pose(&mut sc, &start, &RefineOptions::default()).unwrap();
        (at_truth.mask_iou, errors(&out.pose, &fx.truth, &c))
    };
    let (iou_visible, (rot_visible, d_visible)) = refine(false);
    let (iou_amodal, (rot_amodal, d_amodal)) = refine(true);
    eprintln!(
        "{}: visible silhouette {rot_visible:.2}°, Δz {:.2} mm; amodal {rot_amodal:.2}°, Δz {:.3} mm (z {z:.0})",
        fx.name, d_visible.z, d_amodal.z
    );
    // At the truth the render matches the amodal silhouette, not the visible one.
    assert!(
        iou_amodal > 0.999 && iou_visible < 0.8,
        "{iou_amodal} {iou_visible}"
    );
    assert!(d_amodal.z.abs() < 0.01 * z, "Δz {} mm", d_amodal.z);
    assert!(d_amodal.z.abs() < 0.25 * d_visible.z.abs());
    assert!(rot_amodal < 1.0, "{rot_amodal}°");
    // With a measured depth the size is known: the score compares with the visible silhouette.
    let mut sc = scorer_with(
        &fx,
        &fx.scene,
        &obs,
        ScoreOptions {
            depth: Some(DepthPrior::new(z, 0.1, 1.0).unwrap()),
            ..ScoreOptions::default()
        },
    );
    let with_depth = sc.score(&fx.truth).unwrap().mask_iou;
    assert!(
        (with_depth - iou_visible).abs() < 1e-9,
        "{with_depth} {iou_visible}"
    );
}

/// The region centroid, its true depth, and a start 5° off and 10 % too far (with a small lateral
/// offset), from which the partly hidden patch's refinement must find its distance.
fn too_far_start(fx: &refine_common::Fixture) -> (Vector3<f64>, f64, incusreg_pnp::Pose) {
    let c = fx.scene.region_centroid();
    let z = (fx.truth.rotation * c + fx.truth.translation).z;
    let start = perturb(
        &fx.truth,
        &c,
        Vector3::new(0.0, 1.0, 0.3),
        5.0,
        Vector3::new(0.2, -0.2, 0.1 * z),
    );
    (c, z, start)
}

/// The fixture's output with the visible pixels right of the patch's middle column cleared.
fn hide_right_half(output: &[f32]) -> Vec<f32> {
    let mut hidden = output.to_vec();
    let plane = 64 * 64;
    let cols: Vec<usize> = (0..plane)
        .filter(|&p| output[p] > 0.5)
        .map(|p| p % 64)
        .collect();
    let mid = (cols.iter().min().unwrap() + cols.iter().max().unwrap()) / 2;
    for (p, v) in hidden[..plane].iter_mut().enumerate() {
        if p % 64 > mid {
            *v = 0.0;
        }
    }
    hidden
}

#[test]
fn refinement_returns_from_a_15_degree_2_mm_start() {
    let fx = fixture();
    let obs = Observation::from_network_output(&fx.output, 64, 0.5, None).unwrap();
    let mut sc = scorer(&fx, &fx.scene, &obs);
    let c = fx.scene.region_centroid();
    let starts = [
        (Vector3::new(1.0, 0.0, 0.0), Vector3::new(2.0, 0.0, 0.0)),
        (Vector3::new(0.0, 1.0, 0.0), Vector3::new(0.0, -2.0, 0.0)),
        (
            Vector3::new(1.0, -1.0, 0.5),
            Vector3::new(1.2, 1.2, 1.0).normalize() * 2.0,
        ),
        (
            Vector3::new(0.3, 0.2, 1.0),
            Vector3::new(-1.0, 0.5, -1.5).normalize() * 2.0,
        ),
    ];
    for (axis, shift) in starts {
        let start = perturb(&fx.truth, &c, axis, 15.0, shift);
        let (r0, d0) = errors(&start, &fx.truth, &c);
        assert!((r0 - 15.0).abs() < 1e-6 && (d0.norm() - 2.0).abs() < 1e-6);
        let out = refine_pose(&mut sc, &start, &RefineOptions::default()).unwrap();
        let (rot, d) = errors(&out.pose, &fx.truth, &c);
        eprintln!(
            "{}: axis {axis:?} shift {shift:?} → {rot:.4}°, Δ at centroid {:.4} {:.4} {:.4} mm ({} steps, IoU {:.4})",
            fx.name, d.x, d.y, d.z, out.iterations, out.score.mask_iou
        );
        assert!(rot < 1.0, "rotation error {rot}° from axis {axis:?}");
        assert!(
            d.norm() < 0.1,
            "translation error {d:?} mm from axis {axis:?}"
        );
    }
}

/// `refine_from` (the oracle's truth start) refines a given start exactly as the selection refines
/// its hypotheses, and has nothing to refine when the network sees no incus.
#[test]
fn refine_from_a_given_start_is_the_selection_s_refinement() {
    let fx = fixture();
    let obs = Observation::from_network_output(&fx.output, 64, 0.5, None).unwrap();
    let mut sc = scorer(&fx, &fx.scene, &obs);
    let c = fx.scene.region_centroid();
    let start = perturb(
        &fx.truth,
        &c,
        Vector3::new(1.0, 0.0, 0.0),
        15.0,
        Vector3::zeros(),
    );
    let options = SelectOptions::default();
    let inputs = fixture_inputs(&fx, &[], &options);
    let got = refine_from(&inputs, &start).unwrap().unwrap();
    let want = refine_pose(&mut sc, &start, &options.refine).unwrap();
    assert_eq!(got.pose, want.pose);
    assert!(errors(&got.pose, &fx.truth, &c).0 < 1.0);
    let empty = vec![0.0f32; fx.output.len()];
    let none = SelectInputs {
        network_output: &empty,
        ..inputs
    };
    assert!(refine_from(&none, &start).unwrap().is_none());
}

#[test]
fn the_mirror_ambiguous_hypothesis_is_rejected_by_its_contour() {
    let fx = fixture();
    let obs = Observation::from_network_output(&fx.output, 64, 0.5, None).unwrap();
    let mut sc = scorer(&fx, &fx.scene, &obs);
    let points: Vec<Vector3<f64>> = fx
        .mesh
        .vertices
        .iter()
        .zip(&fx.map.latitude)
        .filter(|(_, l)| l.is_some())
        .map(|(v, _)| Vector3::from(*v))
        .collect();
    let mirror = mirror_pose(&fx.truth, &points);
    let c = fx.scene.region_centroid();
    let (rot, d) = errors(&mirror, &fx.truth, &c);
    // A genuine ambiguity: far in rotation, same place.
    assert!(rot > 20.0 && d.norm() < 1e-6, "mirror {rot}° {d:?}");
    let st = sc.score(&fx.truth).unwrap();
    let sm = sc.score(&mirror).unwrap();
    eprintln!(
        "{}: mirror {rot:.1}° away, IoU {:.3} vs {:.3}, cost {:.3} vs {:.3}",
        fx.name, sm.mask_iou, st.mask_iou, sm.cost, st.cost
    );
    assert!(
        sm.mask_iou < st.mask_iou - 0.05,
        "the mirror's contour agrees: {sm:?}"
    );
    // Offered both (the truth slightly off): scoring alone already picks the true one, and after
    // refinement the answer is the truth, not the mirror.
    let near = perturb(
        &fx.truth,
        &c,
        Vector3::new(0.0, 1.0, 0.0),
        2.0,
        Vector3::new(0.05, 0.0, 0.0),
    );
    let candidates = [mirror, near];
    for refine_top in [0, 2] {
        let opts = SelectOptions {
            refine_top,
            hypotheses: incusreg_infer::hypotheses::HypothesisOptions {
                mirrors: false,
                prior_pose: false,
                ..Default::default()
            },
            ..Default::default()
        };
        let res = select_and_refine(&fixture_inputs(&fx, &candidates, &opts))
            .unwrap()
            .unwrap();
        let (rot, _) = errors(&res.pose, &fx.truth, &c);
        let (from_mirror, _) = errors(&res.pose, &mirror, &c);
        eprintln!(
            "refine_top {refine_top}: winner {}, {rot:.4}° from the truth, margin {:.3}",
            res.source.name(),
            res.margin
        );
        if refine_top == 0 {
            assert_eq!(
                res.source,
                HypothesisSource::Candidate(1),
                "{:?}",
                res.hypotheses
            );
            assert!(res.margin > 0.05 && !res.flagged, "margin {}", res.margin);
        } else {
            assert!(
                rot < 1.0 && from_mirror > 10.0,
                "{rot}° from the truth, {from_mirror}° from the mirror"
            );
        }
    }
}

#[test]
fn selection_from_generated_hypotheses_finds_the_truth_and_reports_its_margin() {
    let fx = fixture();
    let corr = correspondences(&fx);
    assert!(corr.0.len() > 200);
    let prior = refine_common::test_prior(&fx);
    let c = fx.scene.region_centroid();
    // The pipeline's PnP answer, here its mirror partner: the other hypotheses must win.
    let bad = mirror_pose(
        &fx.truth,
        &corr.1.iter().map(|p| p.coords).collect::<Vec<_>>(),
    );
    for mode in [Mode::Fast, Mode::Thorough] {
        let opts = SelectOptions {
            mode,
            ..Default::default()
        };
        let res = select_on_fixture(&fx, &corr, &[bad], Some(&prior), &opts).unwrap();
        let (rot, d) = errors(&res.pose, &fx.truth, &c);
        eprintln!(
            "{} {mode:?}: winner {} ({} hypotheses, {} renders), {rot:.4}°, {:.4} mm, cost {:.4}, runner-up {:?}, margin {:.3}",
            fx.name,
            res.source.name(),
            res.hypotheses.len(),
            res.renders,
            d.norm(),
            res.score.cost,
            res.runner_up_score,
            res.margin
        );
        assert!(
            res.hypotheses
                .iter()
                .any(|h| matches!(h.source, HypothesisSource::Mirror { .. }))
        );
        assert!(
            res.hypotheses
                .iter()
                .any(|h| h.source == HypothesisSource::Prior)
        );
        assert!(rot < 1.0 && d.norm() < 0.1, "{rot}° {d:?}");
        assert_ne!(res.source, HypothesisSource::Candidate(0));
        // Every hypothesis that converged elsewhere is a runner-up; when all agree there is none.
        assert!(!res.flagged, "margin {}", res.margin);
        // 20° from a prior of σ_d ≈ 16°: a usual view.
        assert!(!res.unusual_view && !res.ambiguous);
    }
}

/// A prior whose mean axis lies 50° (≈ 3 σ_d) from the truth: the images still decide the pose,
/// and the report flags it as an unusual view.
#[test]
fn a_pose_far_from_the_prior_is_flagged_as_an_unusual_view() {
    let fx = fixture();
    let prior = refine_common::tilted_prior(&fx, 50.0);
    assert!(50.0 > 2.0 * prior.spread_deg, "σ_d {}", prior.spread_deg);
    let corr = correspondences(&fx);
    let res = select_on_fixture(
        &fx,
        &corr,
        &[fx.truth],
        Some(&prior),
        &SelectOptions::default(),
    )
    .unwrap();
    let (rot, _) = errors(&res.pose, &fx.truth, &fx.scene.region_centroid());
    assert!(rot < 1.0, "{rot}°");
    assert!(
        res.unusual_view && res.flagged,
        "prior_deg {:?}",
        res.score.prior_deg
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let fx = fixture();
    assert!(Observation::from_network_output(&fx.output[1..], 64, 0.5, None).is_err());
    let mut nan = fx.output.clone();
    nan[5] = f32::NAN;
    assert!(Observation::from_network_output(&nan, 64, 0.5, None).is_err());
    let obs = Observation::from_network_output(&fx.output, 64, 0.5, None).unwrap();
    let mut crop = fx.crop;
    crop.size = 32;
    assert!(
        Scorer::new(
            &fx.scene,
            &obs,
            &fx.camera,
            &crop,
            None,
            ScoreOptions::default()
        )
        .is_err()
    );
    // An empty network output: no pose, no error.
    let empty = vec![0f32; 3 * 64 * 64];
    let opts = SelectOptions::default();
    let r = select_and_refine(&SelectInputs {
        network_output: &empty,
        ..fixture_inputs(&fx, &[fx.truth], &opts)
    })
    .unwrap();
    assert!(r.is_none());
}
