//! The viewing prior of the shared cases, recomputed from their ground truth.

mod refine_common;

use incusreg_infer::prior::{Side, ViewingPrior, mirror_rotation, rotation_angle};
use incusreg_mesh::read_mesh;
use incusreg_pnp::Pose;
use nalgebra::{Matrix3, Rotation3, Vector3};

#[test]
fn shared_cases_prior_matches_the_data() {
    let Some(root) = refine_common::shared_data() else {
        eprintln!("skipping: shared data absent (../shared/data/ossicles)");
        return;
    };
    let mut rotations = Vec::new();
    for case in ["5997", "6088", "6742"] {
        let dir = root.join("cases").join(case);
        let pose = Pose::read_text(dir.join("gt_cam_T_obj.txt")).unwrap();
        let mesh = read_mesh(dir.join("ossicles.obj")).unwrap();
        let side = Side::of_atlas_mesh(&mesh.vertices, &mesh.triangles).unwrap();
        assert_eq!(
            side,
            if case == "6742" {
                Side::Left
            } else {
                Side::Right
            },
            "case {case}"
        );
        rotations.push((pose.rotation, side));
    }
    let prior = ViewingPrior::from_rotations(&rotations).unwrap();
    let shipped = ViewingPrior::shared_cases();
    let diff = rotation_angle(&prior.mean, &shipped.mean).to_degrees();
    assert!(diff < 1e-6, "shipped mean is {diff}° off the data's");
    assert!(
        (prior.spread_deg - shipped.spread_deg).abs() < 0.01,
        "{}",
        prior.spread_deg
    );
    // The figure: the (mirrored) cases lie 32–37° from each other.
    let right: Vec<Rotation3<f64>> = rotations
        .iter()
        .map(|(r, s)| {
            if *s == Side::Left {
                mirror_rotation(r)
            } else {
                *r
            }
        })
        .collect();
    for i in 0..3 {
        for j in i + 1..3 {
            let a = rotation_angle(&right[i], &right[j]).to_degrees();
            assert!((31.5..37.5).contains(&a), "cases {i},{j}: {a}°");
        }
        let a = prior.angle_deg(&rotations[i].0, Some(rotations[i].1));
        assert!(a < 25.0, "case {i} is {a}° from the mean");
    }
}

#[test]
fn mirroring_is_an_involution_and_the_left_mean_is_the_mirrored_right_mean() {
    let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
    let m = mirror_rotation(&r);
    assert!((m.matrix().determinant() - 1.0).abs() < 1e-12);
    assert!(rotation_angle(&mirror_rotation(&m), &r) < 1e-6);
    let s = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
    assert!((m.matrix() - s * r.matrix() * s).norm() < 1e-12);
    let p = ViewingPrior::shared_cases();
    let left = p.mean_for(Side::Left);
    assert!(p.angle_deg(&left, Some(Side::Left)) < 1e-9);
    assert!(p.angle_deg(&left, None) < 1e-9);
    // A left-ear view mirrored into the right-ear convention is as far from the mean as before.
    let v = Rotation3::new(Vector3::new(0.1, 0.2, -0.1)) * left;
    let a = p.angle_deg(&v, Some(Side::Left));
    assert!((p.angle_deg(&mirror_rotation(&v), Some(Side::Right)) - a).abs() < 1e-9);
}
