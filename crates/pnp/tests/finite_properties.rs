//! On any finite input `solve_pnp` accepts — focal lengths from 1 px to 10⁸ px, depths from 1 mm
//! to 10 m, any share of garbage correspondences, planar and near-degenerate point sets, with and
//! without RANSAC — it returns an error or a pose in front of the camera whose every figure is a
//! number (issue 32: a pose is never non-finite, never behind the camera).

mod common;

use incusreg_pnp::{Intrinsics, PnpOptions, solve_pnp};
use nalgebra::{Point2, Point3, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

#[derive(Debug, Clone)]
struct Case {
    n: usize,
    focal_log10: f64,
    depth_log10: f64,
    extent_log10: f64,
    flatness: f64,
    noise_px: f64,
    garbage: f64,
    seed: u64,
    ransac: bool,
    mirror: bool,
}

fn case() -> impl Strategy<Value = Case> {
    (
        4usize..120,
        0.0f64..8.0,
        0.0f64..4.0,
        -3.0f64..3.0,
        prop_oneof![Just(0.0), 0.0f64..1.0],
        0.0f64..50.0,
        prop_oneof![Just(0.0), 0.0f64..1.0],
        any::<u64>(),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(
            |(
                n,
                focal_log10,
                depth_log10,
                extent_log10,
                flatness,
                noise_px,
                garbage,
                seed,
                ransac,
                mirror,
            )| Case {
                n,
                focal_log10,
                depth_log10,
                extent_log10,
                flatness,
                noise_px,
                garbage,
                seed,
                ransac,
                mirror,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn solve_pnp_never_returns_a_non_finite_pose_or_one_behind_the_camera(c in case()) {
        let mut rng = Pcg64::seed_from_u64(c.seed);
        let (w, h) = (1920u32, 1080u32);
        let f = 10f64.powf(c.focal_log10);
        let k = Intrinsics::new(
            f,
            f * rng.random_range(0.5..2.0),
            rng.random_range(-(w as f64)..2.0 * w as f64),
            rng.random_range(-(h as f64)..2.0 * h as f64),
            w,
            h,
        )
        .unwrap();
        let extent = 10f64.powf(c.extent_log10);
        let depth = 10f64.powf(c.depth_log10).max(2.0 * extent);
        let offset = Vector3::new(rng.random_range(-50.0..50.0), 0.0, rng.random_range(-50.0..50.0));
        let obj: Vec<Point3<f64>> = (0..c.n)
            .map(|_| {
                Point3::from(
                    Vector3::new(
                        rng.random_range(-extent..extent),
                        rng.random_range(-extent..extent),
                        rng.random_range(-extent..extent) * c.flatness,
                    ) + offset,
                )
            })
            .collect();
        let gt_r = common::random_rotation(&mut rng);
        let centroid: Vector3<f64> = obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / c.n as f64;
        let t = Vector3::new(0.0, 0.0, depth) - gt_r * centroid;
        let img: Vec<Point2<f64>> = obj
            .iter()
            .map(|p| {
                if rng.random::<f64>() < c.garbage {
                    return Point2::new(
                        rng.random_range(-1e6..1e6),
                        rng.random_range(-1e6..1e6),
                    );
                }
                let q = gt_r * p.coords + t;
                match k.project(&q) {
                    Some(uv) => Point2::new(
                        uv.x + c.noise_px * rng.random_range(-1.0..1.0),
                        uv.y + c.noise_px * rng.random_range(-1.0..1.0),
                    ),
                    None => Point2::new(k.cx, k.cy),
                }
            })
            .collect();
        let o = PnpOptions {
            ransac: c.ransac,
            disambiguate_mirror: c.mirror,
            seed: c.seed,
            threshold_px: 8.0 + c.noise_px,
            ..PnpOptions::default()
        };
        if let Ok(r) = solve_pnp(&obj, &img, &k, &o) {
            let m = r.pose.rotation.matrix();
            prop_assert!(m.iter().chain(r.pose.translation.iter()).all(|x| x.is_finite()));
            prop_assert!((m.determinant() - 1.0).abs() < 1e-9);
            prop_assert!(r.pose.transform(&Point3::from(centroid)).z > 0.0, "{:?}", r.pose);
            prop_assert!(r.rmse_px.is_finite() && r.rmse_px >= 0.0);
            prop_assert!(r.std_rot_deg.is_finite());
            prop_assert!(r.std_t_mm.iter().chain(&r.std_centroid_mm).all(|x| x.is_finite()));
            prop_assert!(r.covariance.iter().all(|x| x.is_finite()));
            // Without RANSAC every point is fitted, within the threshold or not.
            prop_assert!(r.inlier_count <= c.n && (r.inlier_count >= 1 || !c.ransac));
            prop_assert!(r.inlier_ratio.is_finite());
        }
    }
}
