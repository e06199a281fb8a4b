//! The viewing prior: its decomposition, its estimate from training cases, and (with the shared
//! data) the leave-one-case-out priors of the three shared cases.

mod refine_common;

use incusreg_infer::prior::{
    PRIOR_SPREAD_DEG, PRIOR_SPREAD_WEIGHT, Side, ViewingPrior, mirror_rotation, rotation_angle,
    swing_twist,
};
use incusreg_mesh::read_mesh;
use incusreg_pnp::Pose;
use nalgebra::{Matrix3, Rotation3, Vector3};

fn axis(r: &Rotation3<f64>) -> Vector3<f64> {
    r.inverse() * Vector3::z()
}

#[test]
fn swing_twist_recomposes_and_separates_roll_from_direction() {
    for (w, roll) in [
        (Vector3::new(0.3, -0.2, 0.0), 0.7),
        (Vector3::new(-0.05, 0.4, 0.0), -2.9),
        (Vector3::new(0.0, 0.0, 0.0), 3.0),
        (Vector3::new(1.2, 0.5, 0.0), 0.0),
    ] {
        let q = Rotation3::new(w) * Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
        let (swing, psi) = swing_twist(&q);
        assert!(swing.z.abs() < 1e-12, "swing has a z part: {swing}");
        assert!((psi - roll).abs() < 1e-9, "{psi} vs {roll}");
        assert!((swing - w).norm() < 1e-9, "{swing} vs {w}");
        let back = Rotation3::new(swing) * Rotation3::from_axis_angle(&Vector3::z_axis(), psi);
        assert!((back.matrix() - q.matrix()).amax() < 1e-9);
        // The swing's angle is the angle between the optical axes.
        assert!((swing.norm() - Vector3::z().angle(&(q * Vector3::z()))).abs() < 1e-9);
    }
}

#[test]
fn roll_is_free_and_direction_is_penalised() {
    let mean = Rotation3::from_euler_angles(0.4, -1.2, 0.3);
    let p = ViewingPrior {
        mean,
        spread_deg: 15.0,
        roll_spread_deg: None,
    };
    // Any roll about the camera's axis costs nothing.
    for roll in [0.5, 2.0, -3.1] {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), roll) * mean;
        assert!(p.cost(&r, Some(Side::Right)) < 1e-12);
        assert!(p.direction_and_roll_deg(&r, Some(Side::Right)).0 < 1e-6);
    }
    // A 15° tilt of the axis is one σ: cost ½.
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 15f64.to_radians()) * mean;
    assert!((p.cost(&r, Some(Side::Right)) - 0.5).abs() < 1e-9);
    let (e, j) = p.whitened_residual(&r, Some(Side::Right));
    assert!((e.norm() - 1.0).abs() < 1e-9 && j.z == 0.0);
    // With a roll spread, roll is penalised too.
    let p = ViewingPrior {
        roll_spread_deg: Some(30.0),
        ..p
    };
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians()) * mean;
    assert!((p.cost(&r, Some(Side::Right)) - 0.5).abs() < 1e-9);
}

#[test]
fn the_estimate_has_the_mean_axis_and_the_pooled_spread() {
    let base = Rotation3::from_euler_angles(0.2, 0.9, -0.4);
    let tilts = [10.0f64, -10.0];
    let rotations: Vec<(Rotation3<f64>, Side)> = tilts
        .iter()
        .map(|d| {
            (
                Rotation3::from_axis_angle(&Vector3::x_axis(), d.to_radians()) * base,
                Side::Right,
            )
        })
        .collect();
    let p = ViewingPrior::from_rotations(&rotations).unwrap();
    assert!(axis(&p.mean).angle(&axis(&base)).to_degrees() < 1e-6);
    let n = 2.0;
    let expected = ((n * 100.0 + PRIOR_SPREAD_WEIGHT * PRIOR_SPREAD_DEG.powi(2))
        / (n + PRIOR_SPREAD_WEIGHT))
        .sqrt();
    assert!((p.spread_deg - expected).abs() < 1e-6, "{}", p.spread_deg);
    assert!(p.roll_spread_deg.is_none());
    // A left ear enters mirrored: the mirrored rotations give the same prior.
    let mirrored: Vec<_> = rotations
        .iter()
        .map(|(r, _)| (mirror_rotation(r), Side::Left))
        .collect();
    let q = ViewingPrior::from_rotations(&mirrored).unwrap();
    assert!(rotation_angle(&p.mean, &q.mean) < 1e-9);
    assert!(ViewingPrior::from_rotations(&[]).is_none());
}

#[test]
fn mirroring_is_an_involution_and_the_left_mean_is_the_mirrored_right_mean() {
    let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
    let m = mirror_rotation(&r);
    assert!((m.matrix().determinant() - 1.0).abs() < 1e-12);
    assert!(rotation_angle(&mirror_rotation(&m), &r) < 1e-6);
    let s = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
    assert!((m.matrix() - s * r.matrix() * s).norm() < 1e-12);
    let p = ViewingPrior::from_rotations(&[(r, Side::Right)]).unwrap();
    let left = p.mean_for(Side::Left);
    assert!(p.angle_deg(&left, Some(Side::Left)) < 1e-9);
    assert!(p.angle_deg(&left, None) < 1e-9);
    // A left-ear view mirrored into the right-ear convention is as far from the mean as before.
    let v = Rotation3::new(Vector3::new(0.1, 0.2, -0.1)) * left;
    let a = p.cost(&v, Some(Side::Left));
    assert!((p.cost(&mirror_rotation(&v), Some(Side::Right)) - a).abs() < 1e-9);
}

#[test]
fn leave_one_case_out_priors_of_the_shared_cases() {
    let Some(root) = refine_common::shared_data() else {
        eprintln!("skipping: shared data absent (../shared/data/ossicles)");
        return;
    };
    let cases = ["5997", "6088", "6742"];
    let mut rotations = Vec::new();
    for case in cases {
        let dir = root.join("cases").join(case);
        let pose = Pose::read_text(dir.join("gt_cam_T_obj.txt")).unwrap();
        let mesh = read_mesh(dir.join("ossicles.obj")).unwrap();
        let side = Side::of_atlas_mesh(&mesh.vertices, &mesh.triangles).unwrap();
        let expected = if case == "6742" {
            Side::Left
        } else {
            Side::Right
        };
        assert_eq!(side, expected, "case {case}");
        rotations.push((pose.rotation, side));
    }
    // The figure: the (mirrored) cases' rotations lie 32–37° from each other.
    let right: Vec<Rotation3<f64>> = rotations
        .iter()
        .map(|(r, s)| match s {
            Side::Left => mirror_rotation(r),
            Side::Right => *r,
        })
        .collect();
    for i in 0..3 {
        for j in i + 1..3 {
            let a = rotation_angle(&right[i], &right[j]).to_degrees();
            assert!((31.5..37.5).contains(&a), "cases {i},{j}: {a}°");
        }
    }
    // Each held-out case against the prior of the two others (docs/experiments/2026-12-13-oracle-diagnostics.md): its axis lies
    // within 2σ of the fold's mean axis (8.1°, 26.5°, 18.7°).
    for (i, case) in cases.iter().enumerate() {
        let others: Vec<_> = (0..3).filter(|&j| j != i).map(|j| rotations[j]).collect();
        let p = ViewingPrior::from_rotations(&others).unwrap();
        let (d, _) = p.direction_and_roll_deg(&rotations[i].0, Some(rotations[i].1));
        eprintln!(
            "held out {case}: axis {d:.1}° from the prior's, σ {:.1}°",
            p.spread_deg
        );
        assert!(d < 2.0 * p.spread_deg, "{case}: {d}° vs σ {}", p.spread_deg);
    }
}
