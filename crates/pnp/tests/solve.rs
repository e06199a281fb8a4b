//! PnP solver behaviour: exact recovery, planar and minimal cases, the near-orthographic
//! microscope, outliers, reproducibility and every error path.

mod common;

use common::{make_scene, microscope_scene, random_rotation};
use incusreg_pnp::metrics::rotation_error_deg;
use incusreg_pnp::{
    Intrinsics, LmOptions, PnpError, PnpOptions, Pose, RobustLoss, epnp, refine_lm, solve_pnp,
};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn ordinary_camera() -> Intrinsics {
    Intrinsics::new(600.0, 620.0, 320.0, 240.0, 640, 480).unwrap()
}

fn box_points(n: usize, rng: &mut Pcg64) -> Vec<Point3<f64>> {
    (0..n)
        .map(|_| {
            Point3::new(
                rng.random_range(-100.0..100.0),
                rng.random_range(-80.0..80.0),
                rng.random_range(-60.0..60.0),
            )
        })
        .collect()
}

fn rot_err_rad(a: &Pose, b: &Pose) -> f64 {
    rotation_error_deg(&a.rotation, &b.rotation).to_radians()
}

fn no_ransac() -> PnpOptions {
    PnpOptions {
        ransac: false,
        ..PnpOptions::default()
    }
}

fn normalised(img: &[Point2<f64>], k: &Intrinsics) -> Vec<Vector2<f64>> {
    img.iter()
        .map(|p| Vector2::new((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy))
        .collect()
}

#[test]
fn exact_recovery_noise_free_ordinary_and_microscope() {
    for seed in 0..5 {
        let mut rng = Pcg64::seed_from_u64(seed);
        let obj = box_points(50, &mut rng);
        let s = make_scene(obj, ordinary_camera(), 900.0, 0.0, 0.0, &mut rng);
        for opts in [no_ransac(), PnpOptions::default()] {
            let r = solve_pnp(&s.obj, &s.img, &s.k, &opts).unwrap();
            assert!(
                rot_err_rad(&r.pose, &s.gt) <= 1e-9,
                "seed {seed}: {:e} rad",
                rot_err_rad(&r.pose, &s.gt)
            );
            assert!((r.pose.translation - s.gt.translation).norm() <= 1e-6);
            assert_eq!(r.inlier_count, 50);
            assert!(r.rmse_px < 1e-6);
        }
        let m = microscope_scene(200, 0.0, 0.0, seed);
        let r = solve_pnp(&m.obj, &m.img, &m.k, &no_ransac()).unwrap();
        assert!(
            rot_err_rad(&r.pose, &m.gt) <= 1e-9,
            "microscope seed {seed}: {:e} rad",
            rot_err_rad(&r.pose, &m.gt)
        );
        assert!((r.pose.translation - m.gt.translation).norm() <= 1e-6);
    }
}

#[test]
fn epnp_alone_is_exact_on_noise_free_data() {
    let mut rng = Pcg64::seed_from_u64(7);
    let obj = box_points(30, &mut rng);
    let s = make_scene(obj, ordinary_camera(), 800.0, 0.0, 0.0, &mut rng);
    let oc: Vec<Vector3<f64>> = s.obj.iter().map(|p| p.coords).collect();
    let pose = epnp(&oc, &normalised(&s.img, &s.k), s.k.fx, s.k.fy).unwrap();
    assert!(
        rot_err_rad(&pose, &s.gt) < 1e-8,
        "{:e}",
        rot_err_rad(&pose, &s.gt)
    );
    assert!((pose.translation - s.gt.translation).norm() < 1e-5);
}

#[test]
fn planar_target_uses_the_planar_case() {
    for seed in 0..5 {
        let mut rng = Pcg64::seed_from_u64(100 + seed);
        // A checkerboard-like plane z = 0 in its own frame, then tilted by the random pose.
        let obj: Vec<Point3<f64>> = (0..40)
            .map(|_| {
                Point3::new(
                    rng.random_range(-100.0..100.0),
                    rng.random_range(-100.0..100.0),
                    0.0,
                )
            })
            .collect();
        let s = make_scene(obj, ordinary_camera(), 700.0, 0.0, 0.0, &mut rng);
        let oc: Vec<Vector3<f64>> = s.obj.iter().map(|p| p.coords).collect();
        let e = epnp(&oc, &normalised(&s.img, &s.k), s.k.fx, s.k.fy).unwrap();
        assert!(
            rot_err_rad(&e, &s.gt) < 1e-7,
            "EPnP planar seed {seed}: {:e}",
            rot_err_rad(&e, &s.gt)
        );
        let r = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
        assert!(rot_err_rad(&r.pose, &s.gt) <= 1e-9);
        // With noise the plane is still recovered well.
        let noisy = make_scene(s.obj.clone(), ordinary_camera(), 700.0, 0.5, 0.0, &mut rng);
        let r = solve_pnp(&noisy.obj, &noisy.img, &noisy.k, &no_ransac()).unwrap();
        assert!(rotation_error_deg(&r.pose.rotation, &noisy.gt.rotation) < 1.0);
    }
}

#[test]
fn four_point_minimal_case() {
    let mut found = 0;
    for seed in 0..10 {
        let mut rng = Pcg64::seed_from_u64(200 + seed);
        let obj = box_points(4, &mut rng);
        let s = make_scene(obj, ordinary_camera(), 800.0, 0.0, 0.0, &mut rng);
        let r = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
        // Four points fix the pose (generically), and they reproject exactly.
        assert!(r.rmse_px < 1e-6, "seed {seed}: rmse {}", r.rmse_px);
        if rot_err_rad(&r.pose, &s.gt) <= 1e-9 {
            found += 1;
        }
        let r = solve_pnp(&s.obj, &s.img, &s.k, &PnpOptions::default()).unwrap();
        assert_eq!(r.inlier_count, 4);
    }
    assert!(
        found >= 9,
        "exact recovery in {found} of 10 four-point cases"
    );
}

#[test]
fn near_orthographic_microscope_no_flips() {
    // f = 50,000 px, 400–950 mm: the regime where a local solver can end in the mirrored pose.
    let mut worst: f64 = 0.0;
    for seed in 0..20 {
        let s = microscope_scene(300, 2.0, 0.0, 1000 + seed);
        let r = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
        let e = rotation_error_deg(&r.pose.rotation, &s.gt.rotation);
        worst = worst.max(e);
        let c: Vector3<f64> =
            s.obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / s.obj.len() as f64;
        let dc =
            (r.pose.rotation * c + r.pose.translation) - (s.gt.rotation * c + s.gt.translation);
        assert!(
            dc.norm() < 10.0,
            "seed {seed}: centroid off by {} mm",
            dc.norm()
        );
        assert!(r.std_rot_deg > 0.0 && r.std_rot_deg < 5.0);
    }
    assert!(worst < 3.0, "worst rotation error {worst} deg");
}

#[test]
fn mirror_start_is_recovered() {
    // Start LM in the mirrored basin explicitly: the solver's disambiguation must not keep it.
    let s = microscope_scene(500, 1.0, 0.0, 77);
    let with = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
    assert!(rotation_error_deg(&with.pose.rotation, &s.gt.rotation) < 2.0);
    // The plain LM from a mirrored start stays in the mirrored basin (that is what the
    // disambiguation guards against): check the premise on this scene.
    let c: Vector3<f64> = s.obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / s.obj.len() as f64;
    let oc: Vec<Vector3<f64>> = s.obj.iter().map(|p| p.coords - c).collect();
    let gt_c = Pose::new(s.gt.rotation, s.gt.translation + s.gt.rotation * c);
    let mut n = Vector3::zeros();
    let mut best = f64::MAX;
    // The patch's flattest direction (object frame) by brute force over a few axes is enough here.
    for a in [Vector3::x(), Vector3::y(), Vector3::z()] {
        let spread: f64 = oc.iter().map(|p| p.dot(&a).powi(2)).sum();
        if spread < best {
            best = spread;
            n = a;
        }
    }
    let v = gt_c.translation.normalize();
    let h = nalgebra::Matrix3::identity() - 2.0 * v * v.transpose();
    let d = nalgebra::Matrix3::identity() - 2.0 * n * n.transpose();
    let mirrored = Pose::new(
        nalgebra::Rotation3::from_matrix(&(h * gt_c.rotation.matrix() * d)),
        gt_c.translation,
    );
    let img = normalised(&s.img, &s.k);
    let lm = refine_lm(&oc, &img, s.k.fx, s.k.fy, &mirrored, &LmOptions::default()).unwrap();
    let stuck = rotation_error_deg(&lm.pose.rotation, &s.gt.rotation);
    let true_fit = refine_lm(&oc, &img, s.k.fx, s.k.fy, &gt_c, &LmOptions::default()).unwrap();
    assert!(
        stuck > 10.0 && lm.cost > true_fit.cost,
        "premise: LM from the mirror should stay there (error {stuck} deg)"
    );
}

#[test]
fn outlier_rejection_with_ransac() {
    for seed in 0..5 {
        let s = microscope_scene(1000, 2.0, 0.3, 300 + seed);
        let r = solve_pnp(&s.obj, &s.img, &s.k, &PnpOptions::default()).unwrap();
        let e = rotation_error_deg(&r.pose.rotation, &s.gt.rotation);
        assert!(e < 2.0, "seed {seed}: {e} deg");
        // Most planted outliers are rejected, the inlier ratio is close to 70 %.
        let kept_outliers = s.outliers.iter().filter(|&&i| r.inliers[i]).count();
        assert!(
            kept_outliers * 20 < s.outliers.len(),
            "{kept_outliers} outliers kept"
        );
        assert!(
            (r.inlier_ratio - 0.7).abs() < 0.05,
            "ratio {}",
            r.inlier_ratio
        );
        assert!(r.rmse_px < 4.0 && r.iterations >= 1);
        // Without RANSAC the same data gives a much worse pose: the test can fail.
        let plain = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
        assert!(plain.rmse_px > r.rmse_px);
    }
    // Ordinary camera, 40 % outliers.
    let mut rng = Pcg64::seed_from_u64(9);
    let obj = box_points(400, &mut rng);
    let s = make_scene(obj, ordinary_camera(), 900.0, 1.0, 0.4, &mut rng);
    let r = solve_pnp(&s.obj, &s.img, &s.k, &PnpOptions::default()).unwrap();
    assert!(rotation_error_deg(&r.pose.rotation, &s.gt.rotation) < 1.0);
}

#[test]
fn robust_losses_downweight_outliers_without_ransac() {
    let mut rng = Pcg64::seed_from_u64(11);
    let obj = box_points(300, &mut rng);
    let s = make_scene(obj, ordinary_camera(), 900.0, 1.0, 0.1, &mut rng);
    let sq = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
    for loss in [
        RobustLoss::Huber { scale_px: 2.0 },
        RobustLoss::Cauchy { scale_px: 2.0 },
    ] {
        let r = solve_pnp(
            &s.obj,
            &s.img,
            &s.k,
            &PnpOptions {
                loss,
                ..no_ransac()
            },
        )
        .unwrap();
        let e = rotation_error_deg(&r.pose.rotation, &s.gt.rotation);
        let e_sq = rotation_error_deg(&sq.pose.rotation, &s.gt.rotation);
        assert!(e < e_sq, "{loss:?}: {e} vs squared {e_sq}");
    }
}

#[test]
fn reproducible_with_a_fixed_seed() {
    let s = microscope_scene(800, 2.0, 0.3, 5);
    let a = solve_pnp(
        &s.obj,
        &s.img,
        &s.k,
        &PnpOptions {
            seed: 42,
            ..Default::default()
        },
    )
    .unwrap();
    let b = solve_pnp(
        &s.obj,
        &s.img,
        &s.k,
        &PnpOptions {
            seed: 42,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(a.pose, b.pose);
    assert_eq!(a.inliers, b.inliers);
    assert_eq!(a.iterations, b.iterations);
}

#[test]
fn lm_refines_a_perturbed_pose_and_reports_covariance() {
    let mut rng = Pcg64::seed_from_u64(21);
    let obj = box_points(200, &mut rng);
    let s = make_scene(obj, ordinary_camera(), 900.0, 0.0, 0.0, &mut rng);
    let oc: Vec<Vector3<f64>> = s.obj.iter().map(|p| p.coords).collect();
    let img = normalised(&s.img, &s.k);
    let start = Pose::new(
        nalgebra::Rotation3::from_scaled_axis(Vector3::new(0.05, -0.03, 0.04)) * s.gt.rotation,
        s.gt.translation + Vector3::new(10.0, -5.0, 30.0),
    );
    let r = refine_lm(&oc, &img, s.k.fx, s.k.fy, &start, &LmOptions::default()).unwrap();
    assert!(r.converged);
    assert!(rot_err_rad(&r.pose, &s.gt) < 1e-9);
    // Noise-free: zero residual variance, zero covariance.
    assert!(r.std_rotation_deg() < 1e-6);

    // With noise, the reported standard deviation tracks the actual scatter of the estimates.
    let mut sq_err = 0.0;
    let mut std_sum = 0.0;
    let trials = 40;
    for t in 0..trials {
        let mut rng = Pcg64::seed_from_u64(500 + t);
        let obj = box_points(100, &mut rng);
        let s = make_scene(obj, ordinary_camera(), 900.0, 1.0, 0.0, &mut rng);
        let r = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
        sq_err += rotation_error_deg(&r.pose.rotation, &s.gt.rotation).powi(2);
        std_sum += r.std_rot_deg;
    }
    let rms = (sq_err / trials as f64).sqrt();
    let mean_std = std_sum / trials as f64;
    assert!(
        rms / mean_std > 0.6 && rms / mean_std < 1.6,
        "RMS error {rms} deg vs mean std {mean_std} deg"
    );
}

#[test]
fn std_t_includes_the_lever_arm() {
    // The same data in two object frames: far from the origin, t's uncertainty grows by the
    // rotation's uncertainty times the lever arm; the centroid's does not change.
    let s = microscope_scene(400, 2.0, 0.0, 3);
    let near = solve_pnp(&s.obj, &s.img, &s.k, &no_ransac()).unwrap();
    let shift = Vector3::new(300.0, -200.0, 250.0);
    let far_obj: Vec<Point3<f64>> = s.obj.iter().map(|p| p + shift).collect();
    let far = solve_pnp(&far_obj, &s.img, &s.k, &no_ransac()).unwrap();
    for a in 0..3 {
        assert!(
            (near.std_centroid_mm[a] - far.std_centroid_mm[a]).abs()
                <= 1e-6 * near.std_centroid_mm[a].max(1e-9)
        );
    }
    let n_far: f64 = far.std_t_mm.iter().map(|x| x * x).sum::<f64>().sqrt();
    let n_near: f64 = near.std_t_mm.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(n_far > 2.0 * n_near, "{n_far} vs {n_near}");
}

#[test]
fn error_paths() {
    let k = ordinary_camera();
    let mut rng = Pcg64::seed_from_u64(1);
    let obj = box_points(10, &mut rng);
    let s = make_scene(obj, k, 800.0, 0.0, 0.0, &mut rng);
    let o = PnpOptions::default();

    assert!(matches!(
        solve_pnp(&s.obj[..3], &s.img[..3], &k, &o),
        Err(PnpError::TooFewPoints { needed: 4, got: 3 })
    ));
    assert!(matches!(
        solve_pnp(&s.obj, &s.img[..9], &k, &o),
        Err(PnpError::InvalidInput(_))
    ));
    let mut bad = s.obj.clone();
    bad[2].y = f64::NAN;
    let e = solve_pnp(&bad, &s.img, &k, &o).unwrap_err();
    assert!(matches!(e, PnpError::InvalidInput(_)) && e.to_string().contains("object point 2"));
    let mut bad = s.img.clone();
    bad[5].x = f64::INFINITY;
    let e = solve_pnp(&s.obj, &bad, &k, &o).unwrap_err();
    assert!(e.to_string().contains("image point 5"));
    for (fx, fy) in [(0.0, 600.0), (-600.0, 600.0), (600.0, f64::NAN)] {
        let kb = Intrinsics { fx, fy, ..k };
        assert!(matches!(
            solve_pnp(&s.obj, &s.img, &kb, &o),
            Err(PnpError::InvalidCamera(_))
        ));
        assert!(Intrinsics::new(fx, fy, 320.0, 240.0, 640, 480).is_err());
    }
    // Collinear object points.
    let line: Vec<Point3<f64>> = (0..8)
        .map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.5 * i as f64))
        .collect();
    let e = solve_pnp(&line, &s.img[..8], &k, &o).unwrap_err();
    assert!(
        matches!(e, PnpError::Degenerate(_)) && e.to_string().contains("collinear"),
        "{e}"
    );
    // Coincident object points.
    let same = vec![Point3::new(1.0, 2.0, 3.0); 6];
    assert!(matches!(
        solve_pnp(&same, &s.img[..6], &k, &o),
        Err(PnpError::Degenerate(_))
    ));
    // Coincident image points.
    let dot = vec![Point2::new(100.0, 100.0); 10];
    let e = solve_pnp(&s.obj, &dot, &k, &o).unwrap_err();
    assert!(matches!(e, PnpError::Degenerate(_)) && e.to_string().contains("image points"));
    // Options.
    for bad in [
        PnpOptions {
            threshold_px: 0.0,
            ..o
        },
        PnpOptions {
            threshold_px: f64::NAN,
            ..o
        },
        PnpOptions {
            confidence: 1.0,
            ..o
        },
        PnpOptions {
            confidence: 0.0,
            ..o
        },
        PnpOptions {
            max_iterations: 0,
            ..o
        },
        PnpOptions {
            sample_size: 3,
            ..o
        },
        PnpOptions {
            loss: RobustLoss::Huber { scale_px: -1.0 },
            ..o
        },
    ] {
        assert!(
            matches!(
                solve_pnp(&s.obj, &s.img, &k, &bad),
                Err(PnpError::InvalidInput(_))
            ),
            "{bad:?}"
        );
    }
    // Pure noise: RANSAC finds no consistent pose with a tiny threshold.
    let noise: Vec<Point2<f64>> = (0..10)
        .map(|_| Point2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)))
        .collect();
    let e = solve_pnp(
        &s.obj,
        &noise,
        &k,
        &PnpOptions {
            threshold_px: 1e-6,
            max_iterations: 50,
            ..o
        },
    )
    .unwrap_err();
    assert!(matches!(e, PnpError::NoSolution(_)), "{e}");
    // EPnP and LM on their own.
    let oc: Vec<Vector3<f64>> = s.obj.iter().map(|p| p.coords).collect();
    let img = normalised(&s.img, &k);
    assert!(matches!(
        epnp(&oc[..3], &img[..3], k.fx, k.fy),
        Err(PnpError::TooFewPoints { .. })
    ));
    let behind = Pose::new(random_rotation(&mut rng), Vector3::new(0.0, 0.0, -1000.0));
    assert!(matches!(
        refine_lm(&oc, &img, k.fx, k.fy, &behind, &LmOptions::default()),
        Err(PnpError::NoSolution(_))
    ));
}

#[test]
fn mirror_check_prevents_flips_with_few_points() {
    // Few points, 2–5 px noise, f = 50,000 px: without the mirror check EPnP + LM sometimes end in
    // the Necker-reversed pose; with it, never.
    let (mut with, mut without) = (0, 0);
    for seed in 0..100 {
        let mut rng = Pcg64::seed_from_u64(4000 + seed);
        let noise = rng.random_range(2.0..5.0);
        let s = microscope_scene(12, noise, 0.0, 5000 + seed);
        for (check, count) in [(true, &mut with), (false, &mut without)] {
            let o = PnpOptions {
                disambiguate_mirror: check,
                ..no_ransac()
            };
            let r = solve_pnp(&s.obj, &s.img, &s.k, &o).unwrap();
            if rotation_error_deg(&r.pose.rotation, &s.gt.rotation) > 90.0 {
                *count += 1;
            }
        }
    }
    assert!(without > 0, "premise: some flips without the check");
    assert_eq!(
        with, 0,
        "{with} flips with the mirror check ({without} without)"
    );
}
