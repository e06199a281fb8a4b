//! The single-frame region refinement on the rendered phantom (`crate::region`'s test frame: the
//! demo frame's pose, shaded bone over mottled tissue): from a pose off as the network's are on
//! the phantom (3–6°, a few tenths of a millimetre, 2–3 % in depth) with the PnP's confident
//! covariance, the rounds find the rotation and the depth; the tracker's settings (the depth held)
//! do not find the depth.

use incusreg_pnp::metrics::rotation_error_deg;
use nalgebra::{Matrix6, Vector6};

use super::*;
use crate::region::tests::{centroid, perturbed, phantom_pose, rendered_frame};

/// A PnP-like covariance: 0.5° in rotation, 0.01 mm laterally, 2 mm in depth.
fn confident() -> Matrix6<f64> {
    let r = 0.5f64.to_radians().powi(2);
    Matrix6::from_diagonal(&Vector6::new(r, r, r, 1e-4, 1e-4, 4.0))
}

#[test]
fn the_rounds_find_the_rotation_and_the_depth_of_a_pose_the_network_got_wrong() {
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let k = Intrinsics::microscope(1920, 1080);
    let truth = phantom_pose();
    let frame = rendered_frame(&mesh, &k, &truth, 11);
    let c = centroid(&mesh);
    let depth = truth.transform(&c.into()).z;
    let starts: [(Vector3<f64>, f64, Vector3<f64>); 3] = [
        (
            Vector3::new(1.0, 1.0, 0.3),
            4.0,
            Vector3::new(-0.1, 0.2, 0.03 * depth),
        ),
        (
            Vector3::new(-1.0, 0.4, 0.0),
            6.0,
            Vector3::new(0.1, 0.1, -0.02 * depth),
        ),
        (Vector3::y(), 3.0, Vector3::new(0.2, 0.0, 0.025 * depth)),
    ];
    for (axis, deg, shift) in starts {
        let start = perturbed(&truth, &c, axis, deg, shift);
        let err = |p: &Pose| {
            let d = p.transform(&c.into()) - truth.transform(&c.into());
            (
                rotation_error_deg(&p.rotation, &truth.rotation),
                d.xy().norm(),
                100.0 * d.z / depth,
            )
        };
        let run = |stage: &RegionStage| {
            refine_in_rounds(
                &frame,
                &mesh.vertices,
                &mesh.triangles,
                &k,
                &start,
                &confident(),
                &c,
                stage,
            )
            .unwrap()
        };
        let stage = RegionStage::default();
        let (pose, summary) = run(&stage);
        let (rot, lateral, dz) = err(&pose);
        eprintln!("start {deg}°, {shift:?}: {rot:.3}°, {lateral:.4} mm, {dz:+.3} % ({summary:?})");
        assert_eq!(summary.rounds, stage.rounds);
        assert!(summary.lines >= 150, "{summary:?}");
        assert!(rot < 0.5, "rotation {rot:.3}° off (start {deg}°)");
        assert!(lateral < 0.02, "lateral {lateral:.4} mm off");
        assert!(
            dz.abs() < 0.5,
            "depth {dz:+.3} % off (start {:+.1} %)",
            100.0 * shift.z / depth
        );
        assert!(
            (summary.moved_deg - rotation_error_deg(&start.rotation, &pose.rotation)).abs() < 1e-6
        );

        // The tracker's settings hold the depth where it started, and so does the stage with a
        // measured depth.
        assert_eq!(stage.holding_depth().joint, JointOptions::default());
        let held = RegionStage {
            joint: JointOptions::default(),
            rounds: stage.rounds,
        };
        let (pose, _) = run(&held);
        let (_, _, dz_held) = err(&pose);
        assert!(dz_held.abs() > 1.5, "the held depth moved: {dz_held:+.3} %");
    }
}

/// A pose that shows nothing of the mesh comes back unchanged, with no round counted.
#[test]
fn nothing_to_see_leaves_the_pose() {
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let k = Intrinsics::microscope(1920, 1080);
    let truth = phantom_pose();
    let frame = rendered_frame(&mesh, &k, &truth, 5);
    let away = Pose::new(
        truth.rotation,
        truth.translation + Vector3::new(500.0, 0.0, 0.0),
    );
    let c = centroid(&mesh);
    let (pose, summary) = refine_in_rounds(
        &frame,
        &mesh.vertices,
        &mesh.triangles,
        &k,
        &away,
        &confident(),
        &c,
        &RegionStage::default(),
    )
    .unwrap();
    assert_eq!((pose, summary.rounds, summary.moved_deg), (away, 0, 0.0));
}
