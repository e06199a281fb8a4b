//! Pose metrics against independent, hand-computed values.

use incusreg_pnp::metrics::{add, adds, mspd, mssd, rotation_error_deg};
use incusreg_pnp::{Intrinsics, PnpError, Pose, pose_errors};
use nalgebra::{Point3, Rotation3, Unit, Vector3};

fn cloud() -> Vec<Point3<f64>> {
    let mut v = Vec::new();
    for i in 0..6 {
        for j in 0..5 {
            for k in 0..4 {
                v.push(Point3::new(
                    20.0 + i as f64,
                    30.0 + 0.7 * j as f64,
                    40.0 + 1.3 * k as f64,
                ));
            }
        }
    }
    v
}

#[test]
fn rotation_angle_matches_construction() {
    let base = Rotation3::from_euler_angles(0.4, -0.2, 1.0);
    for (axis, deg) in [
        (Vector3::x(), 10.0),
        (Vector3::new(1.0, 2.0, -0.5), 10.0),
        (Vector3::z(), 179.5),
        (Vector3::y(), 1e-7),
    ] {
        let r = Rotation3::from_axis_angle(&Unit::new_normalize(axis), f64::to_radians(deg)) * base;
        let e = rotation_error_deg(&r, &base);
        assert!((e - deg).abs() < 1e-9 * deg.max(1.0), "{deg}: {e}");
    }
    assert_eq!(rotation_error_deg(&base, &base), 0.0);
}

#[test]
fn add_mssd_of_a_pure_translation_equal_its_length() {
    let gt = Pose::new(
        Rotation3::from_euler_angles(0.1, 0.2, 0.3),
        Vector3::new(1.0, 2.0, 500.0),
    );
    let d = Vector3::new(0.3, -0.4, 1.2);
    let est = Pose::new(gt.rotation, gt.translation + d);
    let pts = cloud();
    assert!((add(&est, &gt, &pts) - d.norm()).abs() < 1e-12);
    assert!((mssd(&est, &gt, &pts) - d.norm()).abs() < 1e-12);
    // ADD-S never exceeds ADD, and is 0 for the true pose.
    assert!(adds(&est, &gt, &pts) <= add(&est, &gt, &pts) + 1e-12);
    assert_eq!(adds(&gt, &gt, &pts), 0.0);
    // A shift by exactly one grid step along x: every true point (but the last layer) has an
    // estimated point on top of it.
    let step = Pose::new(Rotation3::identity(), Vector3::new(1.0, 0.0, 500.0));
    let zero = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 500.0));
    let expected = (5.0 * 20.0 * 0.0 + 20.0 * 1.0) / 120.0; // the x = 20 layer is 1 mm from its nearest
    assert!((adds(&step, &zero, &pts) - expected).abs() < 1e-12);
}

#[test]
fn mspd_hand_computed() {
    // Two points at depth 100 mm, f = 100 px: a 1 mm shift in x moves every projection by 1 px;
    // a 10 mm shift in depth scales offsets from the principal point by 100/110.
    let k = Intrinsics::new(100.0, 100.0, 50.0, 50.0, 100, 100).unwrap();
    let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(10.0, 0.0, 0.0)];
    let gt = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 100.0));
    let est = Pose::new(Rotation3::identity(), Vector3::new(1.0, 0.0, 100.0));
    assert!((mspd(&est, &gt, &pts, &k).unwrap() - 1.0).abs() < 1e-12);
    let deeper = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 110.0));
    // Point (10, 0, 0): u = 50 + 100·10/100 = 60 vs 50 + 100·10/110 = 59.0909…
    let expected = 10.0 - 1000.0 / 110.0;
    assert!((mspd(&deeper, &gt, &pts, &k).unwrap() - expected).abs() < 1e-12);
    let behind = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, -5.0));
    assert!(matches!(
        mspd(&behind, &gt, &pts, &k),
        Err(PnpError::InvalidPose(_))
    ));
}

#[test]
fn translation_is_measured_at_the_centroid() {
    // A rotation error about the object's own centroid: the centroid does not move, the raw t
    // error is the rotation times the lever arm.
    let pts = cloud();
    let c: Vector3<f64> = pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / pts.len() as f64;
    let gt = Pose::new(
        Rotation3::from_euler_angles(0.2, 0.1, -0.3),
        Vector3::new(5.0, -3.0, 400.0),
    );
    let dr = Rotation3::from_axis_angle(&Vector3::y_axis(), 5f64.to_radians());
    let r = dr * gt.rotation;
    // Keep R c + t equal: t = R_gt c + t_gt − R c.
    let est = Pose::new(r, gt.rotation * c + gt.translation - r * c);
    let e = pose_errors(&est, &gt, Some(&pts), None).unwrap();
    assert!((e.rotation_deg - 5.0).abs() < 1e-9);
    assert!(e.translation_norm_mm < 1e-9 && e.depth_error_pct.abs() < 1e-9);
    let lever = ((dr.matrix() - nalgebra::Matrix3::identity()) * (gt.rotation * c)).norm();
    assert!((e.raw_translation_norm_mm - lever).abs() < 1e-9);
    assert!(e.raw_translation_norm_mm > 3.0);
    assert!(e.add_mm.unwrap() > 0.0 && e.mspd_px.is_none());

    // A pure depth offset of 4 mm at 400 mm: +1 %.
    let est = Pose::new(gt.rotation, gt.translation + Vector3::new(0.0, 0.0, 4.0));
    let e = pose_errors(&est, &gt, None, None).unwrap();
    let zc = gt.translation.z;
    assert!((e.depth_error_pct - 400.0 / zc).abs() < 1e-12);
    assert_eq!(e.translation_mm, [0.0, 0.0, 4.0]);
    assert!(e.add_mm.is_none() && e.adds_mm.is_none() && e.mssd_mm.is_none());
    let k = Intrinsics::microscope(1920, 1080);
    let e = pose_errors(&est, &gt, Some(&pts), Some(&k)).unwrap();
    assert!(e.mspd_px.unwrap() > 0.0);
}

#[test]
fn metric_errors() {
    let gt = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 100.0));
    let bad = Pose::new(Rotation3::identity(), Vector3::new(f64::NAN, 0.0, 100.0));
    assert!(matches!(
        pose_errors(&bad, &gt, None, None),
        Err(PnpError::InvalidPose(_))
    ));
    let pts = [Point3::new(f64::INFINITY, 0.0, 0.0)];
    assert!(matches!(
        pose_errors(&gt, &gt, Some(&pts), None),
        Err(PnpError::InvalidInput(_))
    ));
    let flat = Pose::new(Rotation3::identity(), Vector3::zeros());
    assert!(matches!(
        pose_errors(&gt, &flat, None, None),
        Err(PnpError::InvalidPose(_))
    ));
}
