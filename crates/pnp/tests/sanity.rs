//! Values that parse but are not sane (issue 32): camera files with an absurd image size, focal
//! length or principal point; pose files whose translation is beyond 10 m; intrinsics and
//! correspondences that used to make EPnP's SVD spin for minutes; a solver output that would put
//! the object behind the camera.

mod common;

use std::path::Path;
use std::time::Instant;

use incusreg_pnp::{
    Intrinsics, MAX_NORMALISED_COORDINATE, PnpError, PnpOptions, Pose, pose_errors, solve_pnp,
};
use nalgebra::{Matrix3, Point2, Point3, Rotation3, Vector3};

fn camera(fields: &str) -> Result<Intrinsics, PnpError> {
    let base =
        r#""fx": 50000.0, "fy": 50000.0, "cx": 960.0, "cy": 540.0, "width": 1920, "height": 1080"#;
    // Later keys win in serde_json's map: `fields` overrides the microscope's.
    Intrinsics::from_json_str(
        &format!("{{{base}, {fields}}}"),
        Path::new("cam/camera.json"),
    )
}

fn refusal(fields: &str) -> String {
    let message = camera(fields).unwrap_err().to_string();
    assert!(message.starts_with("cam/camera.json: "), "{message}");
    assert!(!message.contains('\n') && message.len() < 200, "{message}");
    message
}

#[test]
fn camera_files_with_an_image_beyond_16384_px_a_side_are_refused() {
    for (w, h) in [
        (2147483647u64, 2147483647u64),
        (4294967295, 4294967295),
        (1_000_000, 1080),
        (16385, 16),
    ] {
        let m = refusal(&format!(r#""width": {w}, "height": {h}"#));
        assert!(m.contains("16384 pixels a side"), "{m}");
    }
    let k = camera(r#""width": 16384, "height": 16384, "cx": 8192, "cy": 8192"#).unwrap();
    assert_eq!((k.width, k.height), (16384, 16384));
    assert!(refusal(r#""width": 4294967296"#).contains("positive integer"));
}

#[test]
fn camera_files_with_a_principal_point_far_off_the_image_are_refused() {
    for cx in ["1e308", "-1e308", "1e200", "1e100", "3841", "-1921"] {
        let m = refusal(&format!(r#""cx": {cx}"#));
        assert!(m.contains("principal point cx"), "{m}");
    }
    assert!(refusal(r#""cy": -1e308"#).contains("principal point cy"));
    // One image size outside is still a camera (a crop of a larger sensor).
    assert!(camera(r#""cx": 3840, "cy": -1080"#).is_ok());
    // A 300-digit number is quoted in 4 significant digits, not in full.
    let m = refusal(&format!(r#""cx": 1{}"#, "0".repeat(300)));
    assert!(m.contains("1.000e300"), "{m}");
}

#[test]
fn camera_files_with_focal_lengths_out_of_range_are_refused() {
    for f in [
        r#""fx": 0"#,
        r#""fy": -5"#,
        r#""fx": 1e-300"#,
        r#""fy": 0.5"#,
        r#""fx": 1e9"#,
    ] {
        let m = refusal(f);
        assert!(m.contains("fx") || m.contains("fy"), "{m}");
    }
    // The shared cases' layout goes through the same checks.
    let shared =
        r#"{"K": [[50000, 0, 1e308], [0, 50000, 540], [0, 0, 1]], "image_size_wh": [1920, 1080]}"#;
    let m = Intrinsics::from_json_str(shared, Path::new("camera.json"))
        .unwrap_err()
        .to_string();
    assert!(m.contains("principal point cx"), "{m}");
}

#[test]
fn pose_files_need_a_rotation_and_a_translation_within_10_m() {
    let text = |r: [f64; 9], t: [f64; 3]| {
        format!(
            "{} {} {} {}\n{} {} {} {}\n{} {} {} {}\n0 0 0 1\n",
            r[0], r[1], r[2], t[0], r[3], r[4], r[5], t[1], r[6], r[7], r[8], t[2]
        )
    };
    let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let path = Path::new("case/gt_cam_T_obj.txt");
    let refused = |r, t| {
        let m = Pose::from_text(&text(r, t), path).unwrap_err().to_string();
        assert!(m.starts_with("case/gt_cam_T_obj.txt: "), "{m}");
        assert!(!m.contains('\n') && m.len() < 200, "{m}");
        m
    };
    assert!(refused(eye, [0.0, 0.0, -1e20]).contains("-1.000e20 mm"));
    assert!(refused(eye, [1e4 + 1.0, 0.0, 400.0]).contains("10 m"));
    let m = refused(
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0],
        [0.0, 0.0, 400.0],
    );
    assert!(m.contains("not a rotation"), "{m}");
    let m = refused(
        [1.0, 1e-5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 400.0],
    );
    assert!(m.contains("not a rotation"), "{m}");
    assert!(Pose::from_text(&text(eye, [0.0, 0.0, 1e4]), path).is_ok());

    let json = r#"{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 1e300]}"#;
    let m = Pose::from_bop_json_str(json, None, Path::new("pose.json"))
        .unwrap_err()
        .to_string();
    assert!(
        m.starts_with("pose.json: ") && m.contains("1.000e300"),
        "{m}"
    );
}

/// Correspondences of the microscope scene seen through a camera whose principal point is
/// `cx` (built without the file checks, as a library caller can).
fn shifted_scene(cx: f64) -> (Vec<Point3<f64>>, Vec<Point2<f64>>, Intrinsics) {
    let s = common::microscope_scene(400, 0.5, 0.0, 3);
    let k = Intrinsics { cx, ..s.k };
    (s.obj, s.img, k)
}

#[test]
fn an_extreme_principal_point_is_an_error_not_a_spin() {
    // cx = 1e308 made the normalised coordinates ~2e303, whose squares overflowed EPnP's MᵀM to
    // inf, and nalgebra's SVD never converges on inf: `incusreg pose` ran > 200 s at 100 % CPU.
    for cx in [1e308, -1e308, 1e200, 1e100] {
        let (obj, img, k) = shifted_scene(cx);
        assert!(k.validate().is_ok());
        let t = Instant::now();
        let e = solve_pnp(&obj, &img, &k, &PnpOptions::default()).unwrap_err();
        assert!(
            matches!(e, PnpError::InvalidInput(ref m) if m.contains("off the optical axis")),
            "{e}"
        );
        // A hang guard, not a timing: the spin ran for minutes.
        assert!(t.elapsed().as_secs() < 30);
    }
    // Just inside the bound the solver runs (and finds nothing consistent, or something in front).
    let (obj, img, k) = shifted_scene(0.0);
    let k = Intrinsics {
        cx: img[0].x - 0.5 * MAX_NORMALISED_COORDINATE * k.fx,
        ..k
    };
    if let Ok(r) = solve_pnp(&obj, &img, &k, &PnpOptions::default()) {
        assert!(r.pose.translation.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn epnp_on_overflowing_moments_fails_cleanly() {
    // Finite normalised coordinates whose squares overflow: EPnP's system is not finite.
    let obj: Vec<Vector3<f64>> = (0..8)
        .map(|i| Vector3::new(i as f64, (i * i) as f64 % 5.0, (i % 3) as f64))
        .collect();
    let img: Vec<nalgebra::Vector2<f64>> = (0..8)
        .map(|i| nalgebra::Vector2::new(1e200 * (i as f64 + 1.0), -1e200))
        .collect();
    let t = Instant::now();
    assert!(incusreg_pnp::epnp(&obj, &img, 1.0, 1.0).is_err());
    assert!(t.elapsed().as_secs() < 30);
}

#[test]
fn the_solver_refuses_object_points_beyond_its_range() {
    let s = common::microscope_scene(50, 0.5, 0.0, 5);
    let mut obj = s.obj.clone();
    obj[7] = Point3::new(0.0, 2e9, 0.0);
    let e = solve_pnp(&obj, &s.img, &s.k, &PnpOptions::default()).unwrap_err();
    assert!(e.to_string().contains("object point 7"), "{e}");
}

#[test]
fn a_found_pose_is_in_front_with_finite_figures() {
    // Image points mirrored through the principal point: the only exact fit puts the object
    // behind the camera, which no found pose may do.
    let s = common::microscope_scene(200, 0.3, 0.0, 11);
    let mirrored: Vec<Point2<f64>> = s
        .img
        .iter()
        .map(|p| Point2::new(2.0 * s.k.cx - p.x, 2.0 * s.k.cy - p.y))
        .collect();
    let c: Vector3<f64> = s.obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / s.obj.len() as f64;
    for (img, must_find) in [(&s.img, true), (&mirrored, false)] {
        for ransac in [true, false] {
            let o = PnpOptions {
                ransac,
                ..PnpOptions::default()
            };
            match solve_pnp(&s.obj, img, &s.k, &o) {
                Ok(r) => {
                    assert!(r.pose.transform(&Point3::from(c)).z > 0.0);
                    assert!(r.rmse_px.is_finite() && r.std_rot_deg.is_finite());
                    assert!(
                        r.std_t_mm
                            .iter()
                            .chain(&r.std_centroid_mm)
                            .all(|x| x.is_finite())
                    );
                    assert!(r.covariance.iter().all(|x| x.is_finite()));
                }
                Err(e) => assert!(!must_find, "{e}"),
            }
        }
    }
}

#[test]
fn metrics_refuse_a_ground_truth_behind_the_camera() {
    let gt = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, -400.0));
    let est = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 400.0));
    let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
    let e = pose_errors(&est, &gt, Some(&pts), None).unwrap_err();
    assert!(e.to_string().contains("not in front of the camera"), "{e}");
    assert!(
        Pose::from_matrix_parts(&Matrix3::identity(), &Vector3::new(0.0, 0.0, f64::NAN)).is_err()
    );
}

#[test]
fn a_camera_file_missing_one_intrinsic_names_it() {
    let e = Intrinsics::from_json_str(
        r#"{"fx": 50000, "fy": 50000, "cx": 960, "width": 1920, "height": 1080}"#,
        Path::new("camera.json"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("camera.json:") && e.contains("no intrinsics found: \"cy\" missing"),
        "{e}"
    );
    // None of them: the layouts expected, as before.
    let e = Intrinsics::from_json_str(r#"{"width": 1920, "height": 1080}"#, Path::new("c.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no intrinsics found: expected \"fx\""), "{e}");
}

#[test]
fn a_pose_whose_determinant_is_huge_is_refused_in_one_short_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gt.txt");
    std::fs::write(&p, "1e100 0 0 0\n0 1e100 0 0\n0 0 1e100 500\n0 0 0 1\n").unwrap();
    let e = incusreg_pnp::read_pose(&p).unwrap_err().to_string();
    assert!(e.contains("det = 1.000e300"), "{e}");
    assert!(e.len() < 200, "{} characters: {e}", e.len());
}
