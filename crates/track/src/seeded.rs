//! PnP seeded by the prediction: Levenberg–Marquardt from the predicted pose on the frame's
//! correspondences (a Huber loss first, so the outliers do not pull; then least squares on the
//! inliers). It replaces the RANSAC pose when it explains nearly as many correspondences: between
//! two near-equal fits the one continuous with the motion wins, which RANSAC's random samples do not
//! know about (on these nearly orthographic views two fits a few degrees apart often tie).

use incusreg_pnp::{Intrinsics, LmOptions, PnpResult, Pose, RobustLoss, refine_lm};
use nalgebra::{Point2, Point3, Vector2, Vector3};

/// The seeded fit replaces RANSAC's when its inlier count is at least this fraction of RANSAC's.
pub const KEEP_FRACTION: f64 = 0.9;

/// LM from `seed` over the correspondences; inliers within `threshold_px`. `None` when the
/// seed puts the points behind the camera or fewer than 4 remain.
pub fn seeded_pnp(
    object: &[Point3<f64>],
    image: &[Point2<f64>],
    k: &Intrinsics,
    seed: &Pose,
    threshold_px: f64,
) -> Option<PnpResult> {
    if object.len() < 4 || object.len() != image.len() {
        return None;
    }
    // Normalised image coordinates (what `refine_lm` takes; its residuals are in pixels) and the
    // object centred at its centroid: the LM's translation is then the centroid's camera position
    // and its covariance is of (ω, centroid), as PnpResult's.
    let centroid = object.iter().map(|p| p.coords).sum::<Vector3<f64>>() / object.len() as f64;
    let obj: Vec<Vector3<f64>> = object.iter().map(|p| p.coords - centroid).collect();
    let img: Vec<Vector2<f64>> = image
        .iter()
        .map(|p| Vector2::new((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy))
        .collect();
    let centred = |p: &Pose| Pose::new(p.rotation, p.translation + p.rotation * centroid);
    let huber = LmOptions {
        loss: RobustLoss::Huber {
            scale_px: threshold_px,
        },
        max_iterations: 30,
        cost_tolerance: 1e-9,
        step_tolerance: 1e-9,
    };
    let first = refine_lm(&obj, &img, k.fx, k.fy, &centred(seed), &huber).ok()?;
    let inliers = inliers_of(&obj, &img, k, &first.pose, threshold_px);
    let (io, ii): (Vec<_>, Vec<_>) = obj
        .iter()
        .zip(&img)
        .zip(&inliers)
        .filter(|&(_, &keep)| keep)
        .map(|((o, i), _)| (*o, *i))
        .unzip();
    let last = refine_lm(
        &io,
        &ii,
        k.fx,
        k.fy,
        &first.pose,
        &LmOptions {
            loss: RobustLoss::Squared,
            ..huber
        },
    )
    .ok()?;
    let inliers = inliers_of(&obj, &img, k, &last.pose, threshold_px);
    let inlier_count = inliers.iter().filter(|&&b| b).count();
    let c = last.covariance;
    let pose = Pose::new(
        last.pose.rotation,
        last.pose.translation - last.pose.rotation * centroid,
    );
    Some(PnpResult {
        pose,
        inlier_ratio: inlier_count as f64 / obj.len() as f64,
        inlier_count,
        rmse_px: last.rmse_px,
        std_rot_deg: last.std_rotation_deg(),
        std_t_mm: last.std_translation_mm(&(last.pose.rotation * centroid)),
        std_centroid_mm: [3, 4, 5].map(|i| c[(i, i)].max(0.0).sqrt()),
        covariance: c,
        iterations: 0,
        lm_iterations: first.iterations + last.iterations,
        mirror_chosen: false,
        inliers,
    })
}

/// Which centred correspondences (normalised image coordinates) `pose` (centred) projects
/// within the threshold (px).
fn inliers_of(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    k: &Intrinsics,
    pose: &Pose,
    threshold_px: f64,
) -> Vec<bool> {
    obj.iter()
        .zip(img)
        .map(|(o, i)| {
            let x = pose.rotation * o + pose.translation;
            x.z > 0.0
                && Vector2::new(k.fx * (x.x / x.z - i.x), k.fy * (x.y / x.z - i.y)).norm()
                    <= threshold_px
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use incusreg_pnp::metrics::rotation_error_deg;
    use nalgebra::Rotation3;

    #[test]
    fn the_fit_from_a_nearby_seed_recovers_the_pose_and_rejects_outliers() {
        let k = Intrinsics::microscope(1920, 1080);
        let truth = Pose::new(
            Rotation3::from_euler_angles(0.3, -0.2, 0.5),
            Vector3::new(1.0, -0.5, 400.0),
        );
        let mut object = Vec::new();
        let mut image = Vec::new();
        for i in 0..200 {
            let f = i as f64;
            let p = Point3::new(
                (f * 0.37).sin() * 2.0,
                (f * 0.91).cos() * 1.5,
                (f * 0.13).sin(),
            );
            let mut q = k.project(&truth.transform(&p).coords).unwrap();
            if i % 10 == 0 {
                q.x += 80.0;
            }
            object.push(p);
            image.push(q);
        }
        let seed = Pose::new(
            Rotation3::from_euler_angles(0.0, 0.0, 3f64.to_radians()) * truth.rotation,
            truth.translation + Vector3::new(0.2, 0.1, 0.0),
        );
        let r = seeded_pnp(&object, &image, &k, &seed, 4.0).unwrap();
        assert!(rotation_error_deg(&r.pose.rotation, &truth.rotation) < 0.05);
        assert_eq!(r.inlier_count, 180);
        assert!(!r.inliers[0] && r.inliers[1]);
        let c = Point3::new(0.0, 0.0, 0.0);
        assert!((r.pose.transform(&c) - truth.transform(&c)).norm() < 0.5);
    }
}
