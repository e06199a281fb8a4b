//! Levenberg–Marquardt refinement of a pose by its reprojection error in pixels.
//!
//! The rotation is updated on the manifold, `R ← exp([ω]×) R` with ω ∈ so(3) in the camera frame,
//! and the translation additively, so the six parameters are always a local chart at the current
//! estimate (no gimbal lock, no renormalisation). Damping follows Marquardt (1963): the normal
//! equations `(JᵀWJ + λ diag(JᵀWJ)) δ = −JᵀWr`, λ divided by 10 after a step that lowers the cost
//! and multiplied by 10 otherwise. Robust losses are handled by iteratively reweighted least
//! squares (each point's weight from its residual norm at the current estimate).
//!
//! The covariance of (ω, t) is `σ² (JᵀWJ)⁻¹` at the solution, with σ² the weighted residual
//! variance over the 2n − 6 degrees of freedom (Hartley & Zisserman, 2nd ed., §5.2.3).

use nalgebra::{Cholesky, Matrix3, Matrix6, Rotation3, Vector2, Vector3, Vector6};

use crate::{PnpError, Pose};

/// Loss applied to each point's reprojection error norm `r` (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustLoss {
    /// Ordinary least squares, ρ(r) = r².
    Squared,
    /// ρ(r) = r² for r ≤ δ, 2δr − δ² beyond: linear growth, bounded influence.
    Huber { scale_px: f64 },
    /// ρ(r) = c² ln(1 + r²/c²): redescending influence.
    Cauchy { scale_px: f64 },
}

impl RobustLoss {
    #[inline]
    fn rho(&self, r2: f64) -> f64 {
        match *self {
            RobustLoss::Squared => r2,
            RobustLoss::Huber { scale_px: d } => {
                if r2 <= d * d {
                    r2
                } else {
                    2.0 * d * r2.sqrt() - d * d
                }
            }
            RobustLoss::Cauchy { scale_px: c } => c * c * (r2 / (c * c)).ln_1p(),
        }
    }

    /// IRLS weight ρ′(r²) (so that Σ w r² has the same gradient as Σ ρ).
    #[inline]
    fn weight(&self, r2: f64) -> f64 {
        match *self {
            RobustLoss::Squared => 1.0,
            RobustLoss::Huber { scale_px: d } => {
                if r2 <= d * d {
                    1.0
                } else {
                    d / r2.sqrt()
                }
            }
            RobustLoss::Cauchy { scale_px: c } => 1.0 / (1.0 + r2 / (c * c)),
        }
    }

    pub(crate) fn validate(&self) -> Result<(), PnpError> {
        match *self {
            RobustLoss::Squared => Ok(()),
            RobustLoss::Huber { scale_px: s } | RobustLoss::Cauchy { scale_px: s } => {
                if s.is_finite() && s > 0.0 {
                    Ok(())
                } else {
                    Err(PnpError::InvalidInput(format!(
                        "the robust loss scale must be finite and positive, got {s}"
                    )))
                }
            }
        }
    }
}

/// Stopping rules of [`refine_lm`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    pub loss: RobustLoss,
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: f64,
    /// Stop when the step is smaller than this (radians for ω, and relative to ‖t‖ for t).
    pub step_tolerance: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            loss: RobustLoss::Squared,
            max_iterations: 100,
            cost_tolerance: 1e-12,
            step_tolerance: 1e-12,
        }
    }
}

/// Outcome of [`refine_lm`].
#[derive(Debug, Clone, Copy)]
pub struct LmResult {
    pub pose: Pose,
    /// Robust cost Σ ρ(rᵢ) at the solution (px²).
    pub cost: f64,
    /// Root mean square reprojection error (px) over the points used.
    pub rmse_px: f64,
    pub iterations: usize,
    /// Whether a convergence criterion (rather than the iteration limit) stopped it.
    pub converged: bool,
    /// Covariance of (ω [rad], t [mm]) at the solution; ω is a rotation in the camera frame.
    pub covariance: Matrix6<f64>,
}

impl LmResult {
    /// Standard deviation of the rotation angle (degrees): √tr Σ_ωω, the RMS of the rotation error.
    pub fn std_rotation_deg(&self) -> f64 {
        let c = self.covariance;
        (c[(0, 0)] + c[(1, 1)] + c[(2, 2)])
            .max(0.0)
            .sqrt()
            .to_degrees()
    }

    /// Standard deviations (mm) of the translation `t = t_lm − R o` of the same pose expressed in an
    /// object frame whose origin sits at `−o` in the LM's frame; `r_offset` is `R o`. To first order
    /// `δt = δt_lm + [R o]× ω`. With `r_offset = 0` these are the LM translation's own deviations.
    pub fn std_translation_mm(&self, r_offset: &Vector3<f64>) -> [f64; 3] {
        let mut j = nalgebra::Matrix3x6::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(r_offset));
        j.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        let c = j * self.covariance * j.transpose();
        [
            c[(0, 0)].max(0.0).sqrt(),
            c[(1, 1)].max(0.0).sqrt(),
            c[(2, 2)].max(0.0).sqrt(),
        ]
    }
}

#[inline]
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Normal equations and cost at one pose; `None` when a point is not in front of the camera.
struct Linearisation {
    jtj: Matrix6<f64>,
    jtr: Vector6<f64>,
    cost: f64,
    sq_sum: f64,
    weighted_sq_sum: f64,
}

fn linearise(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    pose: &Pose,
    loss: RobustLoss,
) -> Option<Linearisation> {
    let r = *pose.rotation.matrix();
    let t = pose.translation;
    let mut acc = [[0.0f64; 6]; 6];
    let mut g = [0.0f64; 6];
    let (mut cost, mut sq_sum, mut wsq) = (0.0, 0.0, 0.0);
    for (p, q) in obj.iter().zip(img) {
        let rp = r * p;
        let c = rp + t;
        if c.z.is_nan() || c.z <= 0.0 {
            return None;
        }
        let iz = 1.0 / c.z;
        let (xn, yn) = (c.x * iz, c.y * iz);
        let ru = fx * (xn - q.x);
        let rv = fy * (yn - q.y);
        let r2 = ru * ru + rv * rv;
        let w = loss.weight(r2);
        cost += loss.rho(r2);
        sq_sum += r2;
        wsq += w * r2;
        // ∂(u, v)/∂c = [[fx/z, 0, −fx x/z²], [0, fy/z, −fy y/z²]]; ∂c/∂ω = −[Rp]×, ∂c/∂t = I.
        // The rotation part (∂u/∂c)(−[Rp]×) = (Rp × ∂u/∂c)ᵀ, expanded: J = diag(fx/z, fy/z) [a; b];
        // only the upper triangle of JᵀWJ is accumulated.
        let (fxz, fyz) = (fx * iz, fy * iz);
        // a = (−y′xₙ, z′ + x′xₙ, −y′, 1, 0, −xₙ) and b = (−y′yₙ − z′, x′yₙ, x′, 0, 1, −yₙ) with
        // (x′, y′, z′) = Rp; the constant entries are folded by hand (the compiler may not fold
        // multiplications by 0 under IEEE rules), which saves a third of the work per point.
        let (a0, a1, a2, a5) = (-rp.y * xn, rp.z + rp.x * xn, -rp.y, -xn);
        let (b0, b1, b2, b5) = (-rp.y * yn - rp.z, rp.x * yn, rp.x, -yn);
        let wa = w * fxz * fxz;
        let wb = w * fyz * fyz;
        let (ga, gb) = (w * fxz * ru, w * fyz * rv);
        let (aa0, aa1, aa2, aa5) = (wa * a0, wa * a1, wa * a2, wa * a5);
        let (bb0, bb1, bb2, bb5) = (wb * b0, wb * b1, wb * b2, wb * b5);
        acc[0][0] += aa0 * a0 + bb0 * b0;
        acc[0][1] += aa0 * a1 + bb0 * b1;
        acc[0][2] += aa0 * a2 + bb0 * b2;
        acc[0][3] += aa0;
        acc[0][4] += bb0;
        acc[0][5] += aa0 * a5 + bb0 * b5;
        acc[1][1] += aa1 * a1 + bb1 * b1;
        acc[1][2] += aa1 * a2 + bb1 * b2;
        acc[1][3] += aa1;
        acc[1][4] += bb1;
        acc[1][5] += aa1 * a5 + bb1 * b5;
        acc[2][2] += aa2 * a2 + bb2 * b2;
        acc[2][3] += aa2;
        acc[2][4] += bb2;
        acc[2][5] += aa2 * a5 + bb2 * b5;
        acc[3][3] += wa;
        acc[3][5] += aa5;
        acc[4][4] += wb;
        acc[4][5] += bb5;
        acc[5][5] += aa5 * a5 + bb5 * b5;
        g[0] += a0 * ga + b0 * gb;
        g[1] += a1 * ga + b1 * gb;
        g[2] += a2 * ga + b2 * gb;
        g[3] += ga;
        g[4] += gb;
        g[5] += a5 * ga + b5 * gb;
    }
    let jtj = Matrix6::from_fn(|i, j| if i <= j { acc[i][j] } else { acc[j][i] });
    let jtr = Vector6::from_column_slice(&g);
    Some(Linearisation {
        jtj,
        jtr,
        cost,
        sq_sum,
        weighted_sq_sum: wsq,
    })
}

/// Robust cost Σ ρ(rᵢ) of a pose; `None` when a point is not in front of the camera.
pub(crate) fn robust_cost(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    pose: &Pose,
    loss: RobustLoss,
) -> Option<f64> {
    let r = pose.rotation.matrix();
    let t = pose.translation;
    let mut cost = 0.0;
    for (p, q) in obj.iter().zip(img) {
        let c = r * p + t;
        if c.z.is_nan() || c.z <= 0.0 {
            return None;
        }
        let iz = 1.0 / c.z;
        let ru = fx * (c.x * iz - q.x);
        let rv = fy * (c.y * iz - q.y);
        cost += loss.rho(ru * ru + rv * rv);
    }
    Some(cost)
}

fn apply(pose: &Pose, delta: &Vector6<f64>) -> Pose {
    let w = Vector3::new(delta[0], delta[1], delta[2]);
    let dt = Vector3::new(delta[3], delta[4], delta[5]);
    let mut rotation = Rotation3::new(w) * pose.rotation;
    rotation.renormalize();
    Pose::new(rotation, pose.translation + dt)
}

/// Refine `init` over the correspondences (object points, normalised image points) by
/// Levenberg–Marquardt on the pixel reprojection error.
///
/// Errors: fewer than 4 points, or a starting pose that puts a point on or behind the camera plane
/// (the projection is undefined there). Steps that would move a point behind the camera are
/// rejected, so cheirality holds at the solution.
pub fn refine_lm(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
    init: &Pose,
    opts: &LmOptions,
) -> Result<LmResult, PnpError> {
    let n = obj.len().min(img.len());
    if n < 4 {
        return Err(PnpError::TooFewPoints { needed: 4, got: n });
    }
    opts.loss.validate()?;
    let loss = opts.loss;
    let mut pose = *init;
    let mut lin = linearise(obj, img, fx, fy, &pose, loss).ok_or_else(|| {
        PnpError::NoSolution("the starting pose puts object points behind the camera".into())
    })?;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < opts.max_iterations {
        iterations += 1;
        if lin.cost == 0.0 || lin.jtr.amax() <= 1e-300 {
            converged = true;
            break;
        }
        let mut accepted = false;
        // Inner loop: raise λ until a step lowers the cost.
        while lambda < 1e16 {
            let mut a = lin.jtj;
            for i in 0..6 {
                a[(i, i)] += lambda * lin.jtj[(i, i)].max(1e-12);
            }
            let Some(ch) = Cholesky::new(a) else {
                lambda *= 10.0;
                continue;
            };
            let delta = -ch.solve(&lin.jtr);
            // Gauss–Newton's predicted decrease of ½Σwr²-type cost, −2δᵀJᵀWr − δᵀJᵀWJδ: when even
            // the model promises less than the tolerance, the current pose is the minimum to
            // working precision and no trial evaluation is needed.
            let predicted = -2.0 * delta.dot(&lin.jtr) - (lin.jtj * delta).dot(&delta);
            if predicted <= opts.cost_tolerance * lin.cost {
                converged = true;
                break;
            }
            let trial = apply(&pose, &delta);
            match linearise(obj, img, fx, fy, &trial, loss) {
                Some(next) if next.cost < lin.cost => {
                    let rel_drop = (lin.cost - next.cost) / lin.cost;
                    let step_rot = Vector3::new(delta[0], delta[1], delta[2]).norm();
                    let step_t = Vector3::new(delta[3], delta[4], delta[5]).norm()
                        / (1.0 + pose.translation.norm());
                    pose = trial;
                    lin = next;
                    lambda = (lambda / 10.0).max(1e-12);
                    accepted = true;
                    if rel_drop <= opts.cost_tolerance
                        || (step_rot.max(step_t) <= opts.step_tolerance)
                    {
                        converged = true;
                    }
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !accepted {
            // No step lowers the cost at any damping (or none is predicted to): a minimum to
            // working precision.
            converged = true;
            break;
        }
        if converged {
            break;
        }
    }

    let dof = (2 * n).saturating_sub(6).max(1) as f64;
    let sigma2 = lin.weighted_sq_sum / dof;
    let covariance = match lin.jtj.try_inverse() {
        Some(inv) => inv * sigma2,
        None => Matrix6::from_element(f64::INFINITY),
    };
    Ok(LmResult {
        pose,
        cost: lin.cost,
        rmse_px: (lin.sq_sum / n as f64).sqrt(),
        iterations,
        converged,
        covariance,
    })
}
