//! The PnP entry point: validation, conditioning, EPnP or RANSAC, refinement, mirror
//! disambiguation and the quality figures that come with every pose.
//!
//! Conditioning: image points are normalised by K⁻¹ and object points centred on their mean
//! before any solver sees them. With f = 50,000 px and a CT mesh 20–40 mm from its origin, raw
//! coordinates would mix magnitudes of 10⁴ px and 10⁻² rad-scale rays with lever arms that turn
//! every rotation update into a large translation update; centred, the LM's rotation and
//! translation parameters are nearly decoupled and the translation parameter is the camera-frame
//! position of the object's centroid.

use nalgebra::{Matrix6, Point2, Point3, Vector2, Vector3};

use crate::epnp::{check_configuration, epnp, principal_frame};
use crate::lm::{LmOptions, LmResult, RobustLoss, refine_lm, robust_cost};
use crate::mirror::mirror_pose;
use crate::ransac::{
    RansacSettings, gather, inlier_indices, inliers_with_error, msac_cost, ransac,
};
use crate::{Intrinsics, PnpError, Pose};

/// Correspondences the mirror screening refines on.
const MIRROR_SCREEN_POINTS: usize = 128;
/// The mirrored start is refined at all only when its cost is below this multiple of the current
/// solution's. Where the current solution is the wrong one of the pair, the reflection lands near
/// the right one and costs less than it (measured on the incus patch at f = 50,000 px with 12
/// points, 2–5 px noise: ratios 0.07–0.44 in every flipped case); where the data already tell the
/// two apart the ratio is large (5th percentile ≈ 36 with 30–1,000 points), and refining it is
/// wasted work.
const MIRROR_START_RATIO: f64 = 10.0;
/// The mirrored basin is refined in full only when its subset cost is below this multiple of the
/// current solution's: with ≥ 128 points the cost's sampling noise is a few per cent, so a ratio of
/// 1.5 only skips basins that are clearly worse.
const MIRROR_SCREEN_RATIO: f64 = 1.5;

/// A mirrored start whose refinement ends within this angle (degrees) of the current solution has
/// fallen back into the same basin: nothing new to refine. Mirror pairs differ by tens of degrees.
const SAME_BASIN_DEG: f64 = 1.0;

/// The largest object-point coordinate [`solve_pnp`] accepts (in the caller's unit; mm here:
/// 1,000 km). With it every product the solvers form (squared spreads, moments of EPnP's
/// system) stays far inside f64's range.
pub const MAX_OBJECT_COORDINATE: f64 = 1e9;
/// The largest normalised image coordinate `|u − cx| / fx` (or `|v − cy| / fy`) [`solve_pnp`]
/// accepts: a ray 89.99994° off the optical axis. Beyond it the camera, not the point, is wrong
/// (a principal point of 1e308 gave coordinates of 1e303 whose squares overflow).
pub const MAX_NORMALISED_COORDINATE: f64 = 1e6;

/// Settings of [`solve_pnp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpOptions {
    /// Robust estimation (RANSAC + MSAC + LO); without it every point is fitted (with `loss`).
    pub ransac: bool,
    /// Inlier threshold on the reprojection error (px).
    pub threshold_px: f64,
    /// RANSAC confidence of having drawn one all-inlier sample, in (0, 1).
    pub confidence: f64,
    /// Upper bound on RANSAC hypotheses.
    pub max_iterations: usize,
    /// Points per RANSAC sample (≥ 4); see [`crate::ransac`] for why 6.
    pub sample_size: usize,
    /// Seed of the sampling RNG (PCG64): equal seeds give equal results.
    pub seed: u64,
    /// Loss of the final Levenberg–Marquardt refinement.
    pub loss: RobustLoss,
    /// Refine the mirrored pose too and keep the lower cost (see [`crate::mirror`]).
    pub disambiguate_mirror: bool,
}

impl Default for PnpOptions {
    fn default() -> Self {
        PnpOptions {
            ransac: true,
            threshold_px: 8.0,
            confidence: 0.999,
            max_iterations: 1000,
            sample_size: 6,
            seed: 0,
            loss: RobustLoss::Squared,
            disambiguate_mirror: true,
        }
    }
}

/// A pose with its quality figures.
#[derive(Debug, Clone)]
pub struct PnpResult {
    /// `X_cam = R X_obj + t` (mm) in the frame of the object points given.
    pub pose: Pose,
    /// Per correspondence: reprojection error below the threshold (and in front of the camera).
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    pub inlier_ratio: f64,
    /// RMS reprojection error over the inliers (px); without RANSAC, when no point is within
    /// the threshold, over all points.
    pub rmse_px: f64,
    /// Standard deviation of the rotation (degrees, √tr of its covariance: the RMS angle error).
    pub std_rot_deg: f64,
    /// Standard deviations of t per axis (mm). For an object far from its frame's origin these are
    /// dominated by the rotation's uncertainty times that lever arm; see `std_centroid_mm`.
    pub std_t_mm: [f64; 3],
    /// Standard deviations (mm, camera axes) of the camera-frame position of the object points'
    /// centroid — the translation uncertainty that matters for overlay.
    pub std_centroid_mm: [f64; 3],
    /// Covariance of (ω [rad, camera frame], centroid position [mm]).
    pub covariance: Matrix6<f64>,
    /// RANSAC hypotheses drawn (0 without RANSAC).
    pub iterations: usize,
    /// Levenberg–Marquardt iterations of the final refinement.
    pub lm_iterations: usize,
    /// Whether the mirrored pose won over the first solution.
    pub mirror_chosen: bool,
}

/// Above this many correspondences LM first converges on an evenly strided subset of
/// COARSE_POINTS and then polishes on all of them: from a start that close, Gauss–Newton on the
/// full set converges in one or two iterations, so most iterations cost a fraction of a full pass.
const COARSE_POINTS: usize = 256;

fn refine_coarse_to_fine(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    init: &Pose,
    opts: &LmOptions,
) -> Result<LmResult, PnpError> {
    let n = obj.len();
    if n <= 2 * COARSE_POINTS {
        return refine_lm(obj, img, fx, fy, init, opts);
    }
    let stride = n.div_ceil(COARSE_POINTS);
    let so: Vec<Vector3<f64>> = obj.iter().step_by(stride).copied().collect();
    let si: Vec<Vector2<f64>> = img.iter().step_by(stride).copied().collect();
    // The coarse stage only has to bring the pose within Gauss–Newton's quadratic range of the
    // full-set minimum, which differs from the subset's anyway; the fine stage converges fully.
    let coarse_opts = LmOptions {
        cost_tolerance: opts.cost_tolerance.max(1e-8),
        ..*opts
    };
    let coarse = refine_lm(&so, &si, fx, fy, init, &coarse_opts)?;
    let mut fine = refine_lm(obj, img, fx, fy, &coarse.pose, opts)?;
    fine.iterations += coarse.iterations;
    Ok(fine)
}

fn validate(
    obj: &[Point3<f64>],
    img: &[Point2<f64>],
    k: &Intrinsics,
    o: &PnpOptions,
) -> Result<(), PnpError> {
    k.validate()?;
    if obj.len() != img.len() {
        return Err(PnpError::InvalidInput(format!(
            "{} object points but {} image points",
            obj.len(),
            img.len()
        )));
    }
    if obj.len() < 4 {
        return Err(PnpError::TooFewPoints {
            needed: 4,
            got: obj.len(),
        });
    }
    if let Some(i) = obj.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(PnpError::InvalidInput(format!(
            "object point {i} is not finite"
        )));
    }
    if let Some(i) = obj
        .iter()
        .position(|p| p.coords.amax() > MAX_OBJECT_COORDINATE)
    {
        return Err(PnpError::InvalidInput(format!(
            "object point {i} has a coordinate of {:.3e}, beyond ±{MAX_OBJECT_COORDINATE:e}",
            obj[i].coords.amax()
        )));
    }
    if let Some(i) = img.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(PnpError::InvalidInput(format!(
            "image point {i} is not finite"
        )));
    }
    if !(o.threshold_px.is_finite() && o.threshold_px > 0.0) {
        return Err(PnpError::InvalidInput(format!(
            "the inlier threshold must be finite and positive, got {} px",
            o.threshold_px
        )));
    }
    if !(o.confidence > 0.0 && o.confidence < 1.0) {
        return Err(PnpError::InvalidInput(format!(
            "the RANSAC confidence must lie in (0, 1), got {}",
            o.confidence
        )));
    }
    if o.ransac && o.max_iterations == 0 {
        return Err(PnpError::InvalidInput(
            "max_iterations must be at least 1".into(),
        ));
    }
    if o.sample_size < 4 {
        return Err(PnpError::InvalidInput(format!(
            "the RANSAC sample size must be at least 4, got {}",
            o.sample_size
        )));
    }
    o.loss.validate()
}

/// Estimate the pose of an object from 2D–3D correspondences (pixel coordinates, OpenCV axes).
///
/// Errors: fewer than 4 points, mismatched lengths, non-finite values, invalid intrinsics or
/// options, coincident or collinear object points (a coplanar set uses EPnP's planar case),
/// coincident image points, or no pose consistent with the data.
pub fn solve_pnp(
    obj: &[Point3<f64>],
    img: &[Point2<f64>],
    k: &Intrinsics,
    o: &PnpOptions,
) -> Result<PnpResult, PnpError> {
    validate(obj, img, k, o)?;
    let n = obj.len();
    let (fx, fy) = (k.fx, k.fy);
    let centroid: Vector3<f64> = obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
    let obj_c: Vec<Vector3<f64>> = obj.iter().map(|p| p.coords - centroid).collect();
    let img_n: Vec<Vector2<f64>> = img
        .iter()
        .map(|p| Vector2::new((p.x - k.cx) / fx, (p.y - k.cy) / fy))
        .collect();
    if let Some(i) = img_n
        .iter()
        .position(|q| q.x.abs().max(q.y.abs()) > MAX_NORMALISED_COORDINATE)
    {
        return Err(PnpError::InvalidInput(format!(
            "image point {i} lies {:.3e} focal lengths off the optical axis (more than 89.9999°: \
             the camera's principal point or focal length is off)",
            img_n[i].x.abs().max(img_n[i].y.abs())
        )));
    }
    let frame_all = principal_frame(&obj_c)?;
    check_configuration(&frame_all)?;
    let img_mean: Vector2<f64> = img_n.iter().sum::<Vector2<f64>>() / n as f64;
    let img_spread_sq = img_n
        .iter()
        .map(|q| (fx * (q.x - img_mean.x)).powi(2) + (fy * (q.y - img_mean.y)).powi(2))
        .fold(0.0, f64::max);
    if img_spread_sq < 1e-18 {
        return Err(PnpError::Degenerate("the image points coincide".into()));
    }

    let t2 = o.threshold_px * o.threshold_px;
    let (start, iterations) = if o.ransac {
        let s = RansacSettings {
            threshold_px: o.threshold_px,
            confidence: o.confidence,
            max_iterations: o.max_iterations,
            sample_size: o.sample_size,
            seed: o.seed,
        };
        let out = ransac(&obj_c, &img_n, fx, fy, &s)?;
        (out.pose, out.iterations)
    } else {
        // With many points, EPnP only has to find the basin that LM then polishes on every point
        // (coarse-to-fine, below): run it on the same strided subset the coarse LM uses.
        if n > 2 * COARSE_POINTS {
            let stride = n.div_ceil(COARSE_POINTS);
            let so: Vec<Vector3<f64>> = obj_c.iter().step_by(stride).copied().collect();
            let si: Vec<Vector2<f64>> = img_n.iter().step_by(stride).copied().collect();
            (epnp(&so, &si, fx, fy)?, 0)
        } else {
            (epnp(&obj_c, &img_n, fx, fy)?, 0)
        }
    };

    let lm_opts = LmOptions {
        loss: o.loss,
        ..LmOptions::default()
    };
    // Fit the pose to its inlier set (everything without RANSAC), re-selecting inliers until the
    // set is stable.
    let fit = |init: &Pose| -> Result<(LmResult, Vec<usize>), PnpError> {
        if !o.ransac {
            let res = refine_coarse_to_fine(&obj_c, &img_n, fx, fy, init, &lm_opts)?;
            return Ok((res, Vec::new()));
        }
        let mut idx = inlier_indices(&obj_c, &img_n, fx, fy, init, t2);
        let mut pose = *init;
        let mut last = None;
        for _ in 0..3 {
            if idx.len() < 4 {
                return Err(PnpError::NoSolution(format!(
                    "only {} correspondences reproject within {} px",
                    idx.len(),
                    o.threshold_px
                )));
            }
            let (so, si) = gather(&obj_c, &img_n, &idx);
            let res = refine_coarse_to_fine(&so, &si, fx, fy, &pose, &lm_opts)?;
            pose = res.pose;
            let next = inlier_indices(&obj_c, &img_n, fx, fy, &pose, t2);
            let stable = next == idx;
            last = Some((res, idx));
            idx = next;
            if stable {
                break;
            }
        }
        Ok(last.expect("at least one round ran"))
    };
    // The score both candidates are compared by: MSAC over all points with RANSAC, the robust LM
    // cost over all points without.
    let score = |r: &LmResult| -> f64 {
        if o.ransac {
            msac_cost(&obj_c, &img_n, fx, fy, &r.pose, t2, f64::INFINITY).unwrap_or(f64::INFINITY)
        } else {
            r.cost
        }
    };

    let (mut best, best_idx) = fit(&start)?;
    let mut mirror_chosen = false;
    if o.disambiguate_mirror {
        let support: Vec<usize> = if o.ransac { best_idx } else { (0..n).collect() };
        let frame = if support.len() == n {
            frame_all
        } else {
            let support_obj: Vec<Vector3<f64>> = support.iter().map(|&i| obj_c[i]).collect();
            principal_frame(&support_obj)?
        };
        let candidate = mirror_pose(&best.pose, &frame);
        // Screen the mirrored basin on a strided subset first: when its local minimum is clearly
        // worse there (cost ratio above MIRROR_SCREEN_RATIO, far beyond the subset's sampling
        // noise), the full refinement cannot win and is skipped.
        let stride = support.len().div_ceil(MIRROR_SCREEN_POINTS);
        let subset: Vec<usize> = support.iter().step_by(stride).copied().collect();
        let (so, si) = gather(&obj_c, &img_n, &subset);
        let screen_opts = LmOptions {
            max_iterations: 30,
            ..lm_opts
        };
        let here = robust_cost(&so, &si, fx, fy, &best.pose, o.loss);
        let start = robust_cost(&so, &si, fx, fy, &candidate, o.loss);
        if let (Some(here), Some(start)) = (here, start)
            && start < MIRROR_START_RATIO * here
            && let Ok(there) = refine_lm(&so, &si, fx, fy, &candidate, &screen_opts)
            && crate::metrics::rotation_error_deg(&there.pose.rotation, &best.pose.rotation)
                > SAME_BASIN_DEG
            && there.cost < MIRROR_SCREEN_RATIO * here
            && let Ok((alt, _)) = fit(&there.pose)
            && score(&alt) < score(&best)
        {
            // Only a different basin counts as choosing the mirror; the same minimum reached
            // again with a marginally lower cost is the same solution.
            mirror_chosen =
                crate::metrics::rotation_error_deg(&alt.pose.rotation, &best.pose.rotation)
                    > SAME_BASIN_DEG;
            best = alt;
        }
    }

    // Quality figures over the final inliers.
    let pose_c = best.pose;
    let (inl, inlier_sq) = inliers_with_error(&obj_c, &img_n, fx, fy, &pose_c, t2);
    let mut inliers = vec![false; n];
    for &i in &inl {
        inliers[i] = true;
    }
    let rmse_px = if !inl.is_empty() {
        (inlier_sq / inl.len() as f64).sqrt()
    } else if !o.ransac {
        // Without RANSAC every point was fitted: its RMS over all of them is the pose's error.
        best.rmse_px
    } else {
        return Err(PnpError::NoSolution(format!(
            "no correspondence reprojects within {} px of the final pose",
            o.threshold_px
        )));
    };
    let r_c = pose_c.rotation * centroid;
    let pose = Pose::new(pose_c.rotation, pose_c.translation - r_c);
    let s = best.std_translation_mm(&Vector3::zeros());
    // The centred LM's translation is the object centroid's camera-frame position: a pose that
    // puts it on or behind the camera plane, or any figure that is not a number, is no answer.
    if pose_c.translation.z.is_nan() || pose_c.translation.z <= 0.0 {
        return Err(PnpError::NoSolution(format!(
            "the pose puts the object's centroid behind the camera (depth {:.3e})",
            pose_c.translation.z
        )));
    }
    let finite = |x: &f64| x.is_finite();
    if !(pose.rotation.matrix().iter().all(finite)
        && pose.translation.iter().all(finite)
        && rmse_px.is_finite())
    {
        return Err(PnpError::NoSolution(
            "the pose or its reprojection error is not finite".into(),
        ));
    }
    if !best.covariance.iter().all(finite) {
        return Err(PnpError::NoSolution(
            "the correspondences do not determine the pose (its covariance is singular)".into(),
        ));
    }
    Ok(PnpResult {
        pose,
        inlier_count: inl.len(),
        inlier_ratio: inl.len() as f64 / n as f64,
        inliers,
        rmse_px,
        std_rot_deg: best.std_rotation_deg(),
        // t = t_c − R c: the centred LM's translation is the centroid's position.
        std_t_mm: best.std_translation_mm(&r_c),
        std_centroid_mm: s,
        covariance: best.covariance,
        iterations,
        lm_iterations: best.iterations,
        mirror_chosen,
    })
}
