//! The region term's gradient and Hessian and the regularised Newton step (SRT3D, Stoiber et al.,
//! IJCV 2022, its Newton optimisation with Tikhonov regularisation).
//!
//! Each line's posterior is approximated by a Gaussian of its mean μ_i and variance σ_i², so the
//! log-likelihood of the pose is `ln p(θ) ≈ −Σ_i (d_i(θ) − μ_i)² / 2σ_i²` with d_i(θ) the contour
//! position the pose predicts on line i (`lines::Line::position`). With `J_i = ∂d_i/∂θ`:
//!
//! `g = Σ_i (μ_i − d_i)/σ_i² J_i`,  `H = −Σ_i J_i J_iᵀ / σ_i²`;
//!
//! in the local optimisation (every update after the first of a correspondence iteration) the
//! gradient's per-line slope is instead the finite difference of ln p(d) at d_i (SRT3D's local optimisation,
//! `lines::Line::local_slope`). The step is Newton's with Tikhonov regularisation,
//! `θ̂ = (Λ − H)⁻¹ g`, Λ = diag(λ_r I₃, λ_t I₃).
//!
//! The pose variation is the refinement's (`crate::refine`): `R ← exp([ω]×) R`,
//! `t ← exp([ω]×)(t − c) + c + δt`, a rotation about the camera-frame centroid c, so
//! `∂Y/∂ω = −[Y − c]×`, `∂Y/∂δt = I` for a camera-frame point Y, and
//! `J_i = (n̄/s) nᵀ ∂π/∂Y · [−[Y − c]×, I]` (the contour row of `crate::refine`, with the
//! line's normal scaled to segments as the gradient).
//!
//! A second term may join the likelihood: a Gaussian anchor on the pose, `½ eᵀ Λ_a e` with
//! `e = (log(R R_aᵀ), c − c_a)` — the rotation and centroid displacement from the anchor pose in
//! the same parametrisation — which is how the tracker adds the network's (μ, ν) fit (its PnP pose
//! and covariance: the (μ, ν) correspondences' cost linearised at its optimum).

use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};

use super::lines::Line;
use crate::refine::contour_row;

/// The normal equations of the region term at one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Normal {
    /// `−H = Σ J Jᵀ/σ²`: the term's information about the pose variation.
    pub information: Matrix6<f64>,
    /// `g = ∂ ln p/∂θ`.
    pub gradient: Vector6<f64>,
    /// Lines that contributed.
    pub lines: usize,
}

/// The camera-frame point of a line's mesh point at `pose` and its projection; `None` behind
/// the camera.
fn project(k: &Intrinsics, pose: &Pose, x: &Vector3<f64>) -> Option<(Vector3<f64>, [f64; 2])> {
    let y = pose.rotation * x + pose.translation;
    (y.z > 0.0).then(|| (y, [k.fx * y.x / y.z + k.cx, k.fy * y.y / y.z + k.cy]))
}

/// `J = ∂d/∂θ` of a line at the camera-frame point y, c the camera-frame centroid.
pub(crate) fn line_jacobian(
    line: &Line,
    k: &Intrinsics,
    y: &Vector3<f64>,
    c: &Vector3<f64>,
) -> Vector6<f64> {
    let n = line.point.normal;
    contour_row(k, y, c, [n[0] * line.to_segments, n[1] * line.to_segments])
}

/// The predicted contour position of a line at `pose` (segments), `None` behind the camera.
pub(crate) fn line_position(line: &Line, k: &Intrinsics, pose: &Pose) -> Option<f64> {
    project(k, pose, line.object()).map(|(_, u)| line.position(u))
}

/// The region term's gradient and information at `pose`; `local_rate`: the local optimisation's
/// slope (SRT3D's local optimisation) with that learning rate, else the Gaussian (global) one.
pub(crate) fn normal_equations(
    lines: &[Line],
    k: &Intrinsics,
    pose: &Pose,
    centroid: &Vector3<f64>,
    local_rate: Option<f64>,
) -> Normal {
    let c = pose.rotation * centroid + pose.translation;
    let mut information = Matrix6::zeros();
    let mut gradient = Vector6::zeros();
    let mut used = 0;
    for line in lines {
        let Some((y, u)) = project(k, pose, line.object()) else {
            continue;
        };
        let d = line.position(u);
        let slope = match local_rate {
            None => (line.mean - d) / line.variance,
            Some(rate) => match line.local_slope(d, rate) {
                Some(s) => s,
                None => continue,
            },
        };
        let j = line_jacobian(line, k, &y, &c);
        gradient += slope * j;
        information += j * j.transpose() / line.variance;
        used += 1;
    }
    Normal {
        information,
        gradient,
        lines: used,
    }
}

/// The Gaussian (global) log-likelihood `−Σ (d_i − μ_i)²/2σ_i²` at `pose` (lines behind the
/// camera left out): what the global gradient is the derivative of.
#[cfg(test)]
pub(crate) fn log_likelihood(lines: &[Line], k: &Intrinsics, pose: &Pose) -> f64 {
    lines
        .iter()
        .filter_map(|l| {
            line_position(l, k, pose).map(|d| -(d - l.mean).powi(2) / (2.0 * l.variance))
        })
        .sum()
}

/// A Gaussian term on the pose: the anchor pose and the information of its (ω, centroid)
/// variation (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseAnchor {
    pub pose: Pose,
    pub information: Matrix6<f64>,
}

impl PoseAnchor {
    /// `e = (log(R R_aᵀ), c − c_a)` of `pose`, c the camera-frame centroid.
    pub(crate) fn residual(&self, pose: &Pose, centroid: &Vector3<f64>) -> Vector6<f64> {
        // Through the quaternion: `Rotation3::scaled_axis` is NaN at (and near) the identity.
        let w =
            UnitQuaternion::from_rotation_matrix(&(pose.rotation * self.pose.rotation.inverse()))
                .scaled_axis();
        let c = pose.rotation * centroid + pose.translation;
        let ca = self.pose.rotation * centroid + self.pose.translation;
        let dc = c - ca;
        Vector6::new(w.x, w.y, w.z, dc.x, dc.y, dc.z)
    }
}

/// The regularised Newton step `(Λ − H)⁻¹ g` with the anchor's term added (`H −= Λ_a`,
/// `g −= Λ_a e`); `None` when the system is singular or the step not finite.
pub(crate) fn newton_step(
    normal: &Normal,
    tikhonov: &Vector6<f64>,
    anchor: Option<(&PoseAnchor, Vector6<f64>)>,
) -> Option<Vector6<f64>> {
    let mut a = normal.information;
    let mut g = normal.gradient;
    if let Some((an, e)) = anchor {
        a += an.information;
        g -= an.information * e;
    }
    for i in 0..6 {
        a[(i, i)] += tikhonov[i];
    }
    let step = a.cholesky()?.solve(&g);
    step.iter().all(|x| x.is_finite()).then_some(step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::apply;
    use crate::region::contour::ContourPoint;
    use nalgebra::Rotation3;

    fn line(object: Vector3<f64>, centre: [f64; 2], normal: [f64; 2], mean: f64) -> Line {
        let n = (normal[0].hypot(normal[1])).recip();
        let normal = [normal[0] * n, normal[1] * n];
        Line {
            point: ContourPoint {
                object,
                centre,
                normal,
                normal_object: Vector3::zeros(),
                inside_px: 50.0,
                outside_px: 50.0,
                pixel_px: 1.0,
            },
            delta_r: 0.3,
            to_segments: normal[0].abs().max(normal[1].abs()) / 2.0,
            log_distribution: (0..12).map(|i| -((i as f64 - 4.0).powi(2)) / 3.0).collect(),
            mean,
            variance: 0.8,
        }
    }

    fn setup() -> (Intrinsics, Pose, Vector3<f64>, Vec<Line>) {
        let k = Intrinsics {
            fx: 50_000.0,
            fy: 49_800.0,
            cx: 960.0,
            cy: 540.0,
            width: 1920,
            height: 1080,
        };
        let pose = Pose::new(
            Rotation3::from_euler_angles(0.4, -0.3, 1.1),
            Vector3::new(1.2, -0.7, 620.0),
        );
        let centroid = Vector3::new(0.3, -0.2, 0.1);
        let lines = (0..9)
            .map(|i| {
                let f = i as f64;
                let x = Vector3::new(
                    (f * 0.7).sin() * 2.0,
                    (f * 1.3).cos() * 1.5,
                    (f * 0.4).sin(),
                );
                let y = pose.rotation * x + pose.translation;
                let u = [
                    k.fx * y.x / y.z + k.cx + 0.2 * f,
                    k.fy * y.y / y.z + k.cy - 0.1 * f,
                ];
                line(x, u, [(f * 2.1).cos(), (f * 2.1).sin()], 0.4 * f - 1.5)
            })
            .collect();
        (k, pose, centroid, lines)
    }

    /// Each line's analytic `∂d/∂θ` against central differences of its predicted position.
    #[test]
    fn the_line_jacobian_matches_finite_differences() {
        let (k, pose, centroid, lines) = setup();
        let c = pose.rotation * centroid + pose.translation;
        for l in &lines {
            let y = pose.rotation * l.object() + pose.translation;
            let j = line_jacobian(l, &k, &y, &c);
            for q in 0..6 {
                let h = if q < 3 { 1e-7 } else { 1e-5 };
                let mut dp = Vector6::zeros();
                dp[q] = h;
                let plus = line_position(l, &k, &apply(&pose, &centroid, &dp).unwrap()).unwrap();
                let minus =
                    line_position(l, &k, &apply(&pose, &centroid, &(-dp)).unwrap()).unwrap();
                let fd = (plus - minus) / (2.0 * h);
                assert!(
                    (fd - j[q]).abs() < 1e-5 * (1.0 + j[q].abs()),
                    "param {q}: fd {fd} analytic {}",
                    j[q]
                );
            }
        }
    }

    /// The global gradient is the derivative of the Gaussian log-likelihood (central
    /// differences), and where the residuals vanish its information is the negated Hessian
    /// (central differences of the gradient).
    #[test]
    fn the_gradient_is_the_derivative_of_the_log_likelihood() {
        let (k, pose, centroid, lines) = setup();
        let n = normal_equations(&lines, &k, &pose, &centroid, None);
        assert_eq!(n.lines, lines.len());
        for q in 0..6 {
            let h = if q < 3 { 1e-7 } else { 1e-5 };
            let mut dp = Vector6::zeros();
            dp[q] = h;
            let at =
                |d: &Vector6<f64>| log_likelihood(&lines, &k, &apply(&pose, &centroid, d).unwrap());
            let fd = (at(&dp) - at(&(-dp))) / (2.0 * h);
            assert!(
                (fd - n.gradient[q]).abs() < 1e-4 * (1.0 + n.gradient[q].abs()),
                "param {q}: fd {fd} analytic {}",
                n.gradient[q]
            );
        }
        // At residuals of zero the curvature of the projection drops out and the Hessian is
        // exactly −Σ J Jᵀ/σ².
        let at_rest: Vec<Line> = lines
            .iter()
            .map(|l| Line {
                mean: line_position(l, &k, &pose).unwrap(),
                ..l.clone()
            })
            .collect();
        let n = normal_equations(&at_rest, &k, &pose, &centroid, None);
        assert!(n.gradient.norm() < 1e-9);
        for q in 0..6 {
            let h = if q < 3 { 1e-7 } else { 1e-5 };
            let mut dp = Vector6::zeros();
            dp[q] = h;
            let g = |d: &Vector6<f64>| {
                normal_equations(
                    &at_rest,
                    &k,
                    &apply(&pose, &centroid, d).unwrap(),
                    &centroid,
                    None,
                )
                .gradient
            };
            let hess = (g(&dp) - g(&(-dp))) / (2.0 * h);
            for r in 0..6 {
                let an = -n.information[(r, q)];
                assert!(
                    (hess[r] - an).abs() < 1e-4 * (1.0 + n.information[(r, r)].abs()),
                    "H[{r},{q}]: fd {} analytic {an}",
                    hess[r]
                );
            }
        }
        // Local slopes: the finite difference of ln p where d falls inside the distribution.
        let l = &lines[0];
        let s = l.local_slope(-1.2, 1.3).unwrap();
        let (lo, up) = (l.log_distribution[4], l.log_distribution[5]);
        assert!((s - (up - lo) * 1.3 / l.variance).abs() < 1e-12);
        assert!(l.local_slope(6.0, 1.3).is_none() && l.local_slope(-6.0, 1.3).is_none());
    }

    /// With an anchor alone, one Newton step lands on the anchor (the term is quadratic in e and
    /// e's Jacobian is the identity at the anchor to first order).
    #[test]
    fn an_anchor_pulls_the_pose_onto_itself() {
        let (_, pose, centroid, _) = setup();
        let anchor = PoseAnchor {
            pose: apply(
                &pose,
                &centroid,
                &Vector6::new(0.01, -0.02, 0.005, 0.1, -0.05, 0.3),
            )
            .unwrap(),
            information: Matrix6::identity() * 1e4,
        };
        let none = Normal {
            information: Matrix6::zeros(),
            gradient: Vector6::zeros(),
            lines: 0,
        };
        let mut p = pose;
        for _ in 0..3 {
            let e = anchor.residual(&p, &centroid);
            let step = newton_step(&none, &Vector6::zeros(), Some((&anchor, e))).unwrap();
            p = apply(&p, &centroid, &step).unwrap();
        }
        let e = anchor.residual(&p, &centroid);
        assert!(e.norm() < 1e-9, "{e:?}");
    }
}
