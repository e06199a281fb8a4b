//! RANSAC for PnP (Fischler & Bolles 1981) with
//! - MSAC scoring (Torr & Zisserman 2000): cost Σ min(eᵢ², T²), so that among hypotheses with the
//!   same inliers the one that fits them better wins;
//! - an adaptive number of iterations, N = ln(1 − p) / ln(1 − wˢ) for confidence p, inlier ratio w
//!   of the best model so far and sample size s (Hartley & Zisserman, 2nd ed., Alg. 4.5);
//! - local optimisation of every new best model (LO-RANSAC, Chum, Matas & Kittler 2003; Lebeda,
//!   Matas & Chum 2012): Levenberg–Marquardt on (a bounded subset of) its inliers, re-scored;
//! - cheirality in every hypothesis: all sample points in front of the camera, and points behind
//!   it are scored as outliers.
//!
//! Samples hold 6 points rather than EPnP's minimal 4: at f = 50,000 px and 400–950 mm the
//! projection is nearly orthographic and a 4-point EPnP is ill-conditioned (its depth is decided
//! by ~1 px of perspective), while 6 points both stabilise the hypothesis and let a contaminated
//! sample be rejected before scoring, because it cannot reproject its own points within T.
//! Scoring stops as soon as the partial MSAC cost exceeds the best so far (a bail-out in the
//! spirit of Matas & Chum's T(d,d) test, exact here because the cost only grows).

use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_pcg::Pcg64;

use crate::epnp::epnp;
use crate::lm::{LmOptions, RobustLoss, refine_lm};
use crate::{PnpError, Pose};

/// Largest inlier subset the local optimisation fits: enough to pin a 6-DoF pose down far below
/// the noise, while keeping each LO step cheap with thousands of correspondences.
const LO_MAX_POINTS: usize = 256;
/// Local-optimisation rounds per new best model (re-select inliers, refit).
const LO_ROUNDS: usize = 2;

#[derive(Debug, Clone, Copy)]
pub(crate) struct RansacSettings {
    pub threshold_px: f64,
    pub confidence: f64,
    pub max_iterations: usize,
    pub sample_size: usize,
    pub seed: u64,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct RansacOutcome {
    pub pose: Pose,
    pub iterations: usize,
}

/// MSAC cost of `pose`, or `None` as soon as it exceeds `bail`.
#[inline]
pub(crate) fn msac_cost(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    pose: &Pose,
    t2: f64,
    bail: f64,
) -> Option<f64> {
    let r = pose.rotation.matrix();
    let t = pose.translation;
    let mut cost = 0.0;
    for (chunk_o, chunk_i) in obj.chunks(64).zip(img.chunks(64)) {
        for (p, q) in chunk_o.iter().zip(chunk_i) {
            let c = r * p + t;
            let e2 = if c.z > 0.0 {
                let iz = 1.0 / c.z;
                let du = fx * (c.x * iz - q.x);
                let dv = fy * (c.y * iz - q.y);
                (du * du + dv * dv).min(t2)
            } else {
                t2
            };
            cost += e2;
        }
        if cost > bail {
            return None;
        }
    }
    Some(cost)
}

/// Indices of the points whose reprojection error is below the threshold (and in front).
pub(crate) fn inlier_indices(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    pose: &Pose,
    t2: f64,
) -> Vec<usize> {
    inliers_with_error(obj, img, fx, fy, pose, t2).0
}

/// Inlier indices and the sum of their squared reprojection errors, in one pass.
pub(crate) fn inliers_with_error(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    pose: &Pose,
    t2: f64,
) -> (Vec<usize>, f64) {
    let r = pose.rotation.matrix();
    let t = pose.translation;
    let mut out = Vec::with_capacity(obj.len());
    let mut sum = 0.0;
    for (i, (p, q)) in obj.iter().zip(img).enumerate() {
        let c = r * p + t;
        if c.z > 0.0 {
            let iz = 1.0 / c.z;
            let du = fx * (c.x * iz - q.x);
            let dv = fy * (c.y * iz - q.y);
            let e2 = du * du + dv * dv;
            if e2 < t2 {
                out.push(i);
                sum += e2;
            }
        }
    }
    (out, sum)
}

pub(crate) fn gather(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    idx: &[usize],
) -> (Vec<Vector3<f64>>, Vec<Vector2<f64>>) {
    (
        idx.iter().map(|&i| obj[i]).collect(),
        idx.iter().map(|&i| img[i]).collect(),
    )
}

/// Iterations needed to draw one all-inlier sample with probability `confidence`.
pub(crate) fn adaptive_iterations(
    inlier_ratio: f64,
    sample_size: usize,
    confidence: f64,
    cap: usize,
) -> usize {
    let p_good = inlier_ratio.clamp(0.0, 1.0).powi(sample_size as i32);
    if p_good >= 1.0 {
        return 1;
    }
    if p_good <= 0.0 {
        return cap;
    }
    let n = (1.0 - confidence).ln() / (1.0 - p_good).ln();
    if n.is_finite() {
        (n.ceil() as usize).clamp(1, cap)
    } else {
        cap
    }
}

pub(crate) fn ransac(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    s: &RansacSettings,
) -> Result<RansacOutcome, PnpError> {
    let n = obj.len();
    let sample_size = s.sample_size.clamp(4, n);
    let t2 = s.threshold_px * s.threshold_px;
    let mut rng = Pcg64::seed_from_u64(s.seed);
    let lo_opts = LmOptions {
        loss: RobustLoss::Squared,
        max_iterations: 10,
        cost_tolerance: 1e-6,
        step_tolerance: 1e-9,
    };

    let mut best_cost = f64::INFINITY;
    let mut best_pose: Option<Pose> = None;
    let mut needed = s.max_iterations;
    let mut iterations = 0;
    let mut sample_obj = vec![Vector3::zeros(); sample_size];
    let mut sample_img = vec![Vector2::zeros(); sample_size];
    while iterations < needed {
        iterations += 1;
        let idx = rand::seq::index::sample(&mut rng, n, sample_size);
        for (k, i) in idx.iter().enumerate() {
            sample_obj[k] = obj[i];
            sample_img[k] = img[i];
        }
        let Ok(hyp) = epnp(&sample_obj, &sample_img, fx, fy) else {
            continue;
        };
        // Cheirality and self-consistency of the sample: a sample containing a gross outlier
        // cannot reproject all its own points within T, so it is dropped before scoring.
        if !sample_consistent(&sample_obj, &sample_img, fx, fy, &hyp, t2) {
            continue;
        }
        let Some(cost) = msac_cost(obj, img, fx, fy, &hyp, t2, best_cost) else {
            continue;
        };
        if cost >= best_cost {
            continue;
        }
        // LO-RANSAC: polish the new best model on its inliers.
        let (mut pose, mut pose_cost) = (hyp, cost);
        for _ in 0..LO_ROUNDS {
            let inl = inlier_indices(obj, img, fx, fy, &pose, t2);
            if inl.len() < sample_size.max(6) {
                break;
            }
            let stride = inl.len().div_ceil(LO_MAX_POINTS);
            let subset: Vec<usize> = inl.iter().step_by(stride).copied().collect();
            let (so, si) = gather(obj, img, &subset);
            let Ok(res) = refine_lm(&so, &si, fx, fy, &pose, &lo_opts) else {
                break;
            };
            match msac_cost(obj, img, fx, fy, &res.pose, t2, pose_cost) {
                Some(c) if c < pose_cost => {
                    pose = res.pose;
                    pose_cost = c;
                }
                _ => break,
            }
        }
        best_cost = pose_cost;
        best_pose = Some(pose);
        let inliers = inlier_indices(obj, img, fx, fy, &pose, t2).len();
        needed = adaptive_iterations(
            inliers as f64 / n as f64,
            sample_size,
            s.confidence,
            s.max_iterations,
        );
    }
    let pose = best_pose.ok_or_else(|| {
        PnpError::NoSolution(format!(
            "RANSAC found no pose consistent with any sample in {iterations} iterations (threshold {} px)",
            s.threshold_px
        ))
    })?;
    Ok(RansacOutcome { pose, iterations })
}

/// All sample points in front of the camera and within the threshold.
fn sample_consistent(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    pose: &Pose,
    t2: f64,
) -> bool {
    inlier_indices(obj, img, fx, fy, pose, t2).len() == obj.len()
}
