//! Render-and-compare refinement of a pose (the selection among hypotheses that uses it:
//! `crate::select`).
//!
//! Levenberg–Marquardt over the 6 pose parameters on the robust (μ, ν) residuals of the score
//! (`crate::score`), `r_p = (μ, ν)_pred(p) − (μ, ν)_render(p; pose)` at every crop pixel p both
//! predicted visible and rendered in the mapped region, plus the contour residuals of the rendered
//! outline against the predicted silhouette (`crate::silhouette`, from the second level on) and the
//! prior's rotation residual.
//! Derivatives are analytic, through the rendered triangle: with the triangle f at p held fixed,
//! the pixel's ray `s·d` (crop camera, d_z = 1) meets f's plane `n·Y = g + n·t` (camera frame,
//! n = R m) at `s = (g + n·t)/(n·d)`, the object point is `X = Rᵀ(s d − t)` and
//! `(μ, ν) = G_f X + const` (G_f the in-plane gradient of f's affine map). For the update
//! `R ← exp([ω]×) R`, `t ← exp([ω]×)(t − c) + c + δt` (rotation about the region's camera-frame
//! centroid c, which decouples rotation from translation at a 400–950 mm lever arm), with
//! `W = s d − t`:
//!
//! `∂X/∂ω = Rᵀ(d aᵀ + [W]×) + ∂X/∂t [c − t]×`, `a = (W × n)/(n·d)`;  `∂X/∂δt = Rᵀ(d nᵀ/(n·d) − I)`.
//!
//! The triangle assignment, the residual set and the IRLS weights (Geman–McClure,
//! `w = 1/(1 + x)²`, `x = |r|²/σ²`) are refreshed by re-rendering after every accepted step; a step
//! is accepted when it lowers the full score, so the silhouette term vetoes (μ, ν) steps that would
//! slide the patch off the predicted mask. Coarse-to-fine: σ_uv is annealed from wide (every pixel
//! pulls, for starts tens of degrees off) to the score's own (outliers of the network stop pulling).

use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Cholesky, Matrix3, Matrix6, Rotation3, Vector3, Vector6};

use crate::InferError;
use crate::plane_hit::ray_plane_barycentrics;
use crate::score::{MappedScene, Score, Scorer, wrap};
use crate::silhouette::SignedDistance;

/// Settings of [`refine_pose`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOptions {
    /// σ_uv per coarse-to-fine level, ending at the score's own (`ScoreOptions::uv_scale`).
    pub uv_scales: Vec<f64>,
    /// Accepted LM steps at most, per level.
    pub iterations_per_level: usize,
    /// Stop the last level when a step rotates less than this (radians) and moves less than
    /// `step_tolerance` mm.
    pub step_tolerance: f64,
    /// The same for the coarser levels, which only have to bring the pose into the last one's
    /// basin.
    pub coarse_step_tolerance: f64,
    /// Include the viewing prior's MAP term in the local refinement. Off by default: the prior
    /// then only ranks the refined hypotheses (which basin), and never pulls a pose the images
    /// determine (docs/pose_refinement.md: on an exact synthetic render it moved the pose by
    /// 0.26° / 0.5 mm in depth).
    pub use_prior: bool,
    /// Weight of the contour term (`crate::silhouette`: rendered contour pixels onto the
    /// predicted silhouette's boundary) against the (μ, ν) term, each a mean over its pixels;
    /// 0 leaves it out.
    pub silhouette_weight: f64,
    /// The contour term's Geman–McClure scale (crop pixels) per level, paired with `uv_scales`
    /// (the last one serves any further level); 0 leaves the term out of that level. Off at the
    /// coarsest level: a patch far off the predicted mask has a contour that only touches it on
    /// one side, and pulling that side onto the boundary is a poor local optimum, while the wide
    /// (μ, ν) loss brings the patch over the mask.
    pub silhouette_scales: Vec<f64>,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            uv_scales: vec![0.25, 0.1, 0.05],
            iterations_per_level: 12,
            step_tolerance: 1e-6,
            coarse_step_tolerance: 1e-4,
            use_prior: false,
            silhouette_weight: 1.0,
            silhouette_scales: vec![0.0, 4.0, 2.0],
        }
    }
}

/// The outcome of [`refine_pose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refined {
    pub pose: Pose,
    pub score: Score,
    /// Accepted steps over all levels.
    pub iterations: usize,
}

/// Normal equations of the (μ, ν) + prior residuals at the last render of the scorer.
struct Normal {
    h: Matrix6<f64>,
    g: Vector6<f64>,
}

/// A contour pixel's centre lies half a pixel inside the rendered region's outline, so at the
/// right pose it lies half a pixel inside the predicted one: its residual is `D + ½`.
const CONTOUR_INSET: f64 = 0.5;

/// The contour term of one linearisation: the object points seen at the rendered contour pixels
/// (held fixed on the object), its weight and its robust scale (crop pixels).
struct ContourTerm<'c> {
    points: &'c [Vector3<f64>],
    weight: f64,
    scale: f64,
}

/// The contour residual `D + ½` of the camera-frame point `y` and ∇D at its projection through
/// the crop camera `k`; `None` behind the camera.
fn contour_residual(
    sdf: &SignedDistance,
    k: &Intrinsics,
    y: &Vector3<f64>,
) -> Option<(f64, [f64; 2])> {
    if y.z <= 0.0 {
        return None;
    }
    let (d, grad) = sdf.sample(k.fx * y.x / y.z + k.cx, k.fy * y.y / y.z + k.cy);
    Some((d + CONTOUR_INSET, grad))
}

fn linearise(
    sc: &Scorer<'_>,
    pose: &Pose,
    uv_scale: f64,
    use_prior: bool,
    contour: Option<&ContourTerm<'_>>,
) -> Option<Normal> {
    let s = sc.scene;
    let o = sc.obs;
    let k = &sc.camera;
    let r = pose.rotation.matrix();
    let rt = r.transpose();
    let t = pose.translation;
    let c = pose.rotation * s.region_centroid + t;
    let c_t = skew(&(c - t));
    let inv_s2 = 1.0 / (uv_scale * uv_scale);
    let norm = sc.options.uv_weight / o.count.max(1) as f64;
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    let mut used = 0usize;
    for px in &sc.mapped {
        let i = px.index as usize;
        if !o.visible[i] {
            continue;
        }
        let res = [o.mu[i] as f64 - px.uv[0], wrap(o.nu[i] as f64 - px.uv[1])];
        let x = (res[0] * res[0] + res[1] * res[1]) * inv_s2;
        // d/dr of ρ(|r|²/σ²) with ρ(x) = x/(1+x) is 2ρ'(x) r/σ², ρ' = 1/(1+x)²: the IRLS weight.
        let w = norm * 2.0 * inv_s2 / ((1.0 + x) * (1.0 + x));
        let Some(RayHit { d, n, nd, wv }) = ray_hit(s, k, pose, px.face, i, o.size) else {
            continue;
        };
        let a = wv.cross(&n) / nd;
        let dx_dt = rt * (d * n.transpose() / nd - Matrix3::identity());
        let dx_dw = rt * (d * a.transpose() + skew(&wv)) + dx_dt * c_t;
        let gf = s.uv_gradient[px.face as usize];
        // r = pred − render: ∂r/∂δ = −G ∂X/∂δ.
        let jw = -(gf * dx_dw);
        let jt = -(gf * dx_dt);
        for q in 0..2 {
            let row6 = Vector6::new(
                jw[(q, 0)],
                jw[(q, 1)],
                jw[(q, 2)],
                jt[(q, 0)],
                jt[(q, 1)],
                jt[(q, 2)],
            );
            h += w * row6 * row6.transpose();
            g += w * row6 * res[q];
        }
        used += 1;
    }
    if used < 6 {
        return None;
    }
    if let (Some(ct), Some(sdf)) = (contour, sc.silhouette.as_ref()) {
        let inv_c2 = 1.0 / (ct.scale * ct.scale);
        let norm_c = ct.weight / ct.points.len().max(1) as f64;
        for x in ct.points {
            let y = r * x + t;
            let Some((d, grad)) = contour_residual(sdf, k, &y) else {
                continue;
            };
            let xr = d * d * inv_c2;
            let w = norm_c * 2.0 * inv_c2 / ((1.0 + xr) * (1.0 + xr));
            let row6 = contour_row(k, &y, &c, grad);
            h += w * row6 * row6.transpose();
            g += w * row6 * d;
        }
    }
    if let Some(dp) = sc.options.depth {
        // ½ w e², e = ln(z/z₀)/σ with z the region centroid's depth: the step moves that centroid
        // by δt exactly (rotation is about it), so ∂e/∂δt_z = 1/(zσ) and nothing else.
        if let Some(e) = dp.residual(c.z) {
            let j = 1.0 / (c.z * dp.sigma);
            h[(5, 5)] += dp.weight * j * j;
            g[5] += dp.weight * j * e;
        }
    }
    if let Some(p) = sc.prior.filter(|_| use_prior) {
        // ½ w |e|² with e the whitened swing–twist residual (crate::prior), J ≈ diag(j).
        let (e, j) = p.whitened_residual(&pose.rotation, s.side());
        let wp = sc.options.prior_weight;
        for q in 0..3 {
            h[(q, q)] += wp * j[q] * j[q];
            g[q] += wp * j[q] * e[q];
        }
    }
    Some(Normal { h, g })
}

/// ∂r/∂(ω, δt) of a contour residual `r = D(π(Y))` at the camera-frame point Y, with ∇D = `grad`
/// at its projection: ∂(u, v)/∂Y of the pinhole `k`, then `Y' = exp([ω]×)(Y − c) + c + δt`
/// (c the region centroid in the camera frame), so ∂Y'/∂ω = −[Y − c]× and ∂Y'/∂δt = I.
pub(crate) fn contour_row(
    k: &Intrinsics,
    y: &Vector3<f64>,
    c: &Vector3<f64>,
    grad: [f64; 2],
) -> Vector6<f64> {
    let dd_dy = Vector3::new(
        grad[0] * k.fx / y.z,
        grad[1] * k.fy / y.z,
        -(grad[0] * k.fx * y.x + grad[1] * k.fy * y.y) / (y.z * y.z),
    );
    let jw = skew(&(y - c)) * dd_dy;
    Vector6::new(jw.x, jw.y, jw.z, dd_dy.x, dd_dy.y, dd_dy.z)
}

pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Apply a step (ω about the region centroid, δt) to a pose; `None` for a step that is not
/// finite or gives a pose that is not (a score that overflowed gives a NaN gradient).
pub(crate) fn apply(
    pose: &Pose,
    centroid_obj: &Vector3<f64>,
    delta: &Vector6<f64>,
) -> Option<Pose> {
    if !delta.iter().all(|x| x.is_finite()) {
        return None;
    }
    let w = Vector3::new(delta[0], delta[1], delta[2]);
    let dt = Vector3::new(delta[3], delta[4], delta[5]);
    let q = Rotation3::new(w);
    let c = pose.rotation * centroid_obj + pose.translation;
    let rotation = incusreg_pnp::nearest_rotation(&(q * pose.rotation).into_inner())?;
    let t = q * (pose.translation - c) + c + dt;
    t.iter()
        .all(|x| x.is_finite())
        .then(|| Pose::new(rotation, t))
}

/// Refine `init` by Levenberg–Marquardt on the render-and-compare residuals (module docs).
pub fn refine_pose(
    sc: &mut Scorer<'_>,
    init: &Pose,
    opts: &RefineOptions,
) -> Result<Refined, InferError> {
    let final_scale = sc.options.uv_scale;
    let start = sc.score(init)?;
    let mut pose = *init;
    let mut iterations = 0;
    let levels: Vec<f64> = if opts.uv_scales.is_empty() {
        vec![final_scale]
    } else {
        opts.uv_scales.clone()
    };
    let mut result = Ok(());
    for (l, &scale) in levels.iter().enumerate() {
        let tol = if l + 1 == levels.len() {
            opts.step_tolerance
        } else {
            opts.coarse_step_tolerance
        };
        let contour_scale = opts
            .silhouette_scales
            .get(l)
            .or(opts.silhouette_scales.last())
            .copied()
            .unwrap_or(2.0);
        if let Err(e) = level(
            sc,
            &mut pose,
            scale,
            contour_scale,
            tol,
            opts,
            &mut iterations,
        ) {
            result = Err(e);
            break;
        }
    }
    result?;
    let score = sc.score(&pose)?;
    let cost = |s: &Score| if opts.use_prior { s.cost } else { s.data_cost };
    // The steps minimise the smooth (μ, ν) model; the full score (silhouette included) has the
    // last word: a refinement that made it worse is not taken.
    if cost(&score) > cost(&start) {
        sc.score(init)?;
        return Ok(Refined {
            pose: *init,
            score: start,
            iterations: 0,
        });
    }
    Ok(Refined {
        pose,
        score,
        iterations,
    })
}

/// A residual pixel of one linearisation: crop pixel, triangle held fixed, predicted (μ, ν).
struct Residual {
    index: u32,
    face: u32,
    pred: [f64; 2],
}

/// The robust (μ, ν) cost of `pose` with every residual pixel's triangle held fixed (its plane
/// extended beyond its edges), plus the prior term when used: smooth in the pose, unlike the
/// rendered score, whose pixel sets change in steps of one pixel (1/N of the IoU each, more than
/// the (μ, ν) gain of a last sub-pixel step).
fn model_cost(
    sc: &Scorer<'_>,
    res: &[Residual],
    pose: &Pose,
    scale: f64,
    use_prior: bool,
    contour: Option<&ContourTerm<'_>>,
) -> f64 {
    let s = sc.scene;
    let k = &sc.camera;
    let size = sc.obs.size;
    let inv_s2 = 1.0 / (scale * scale);
    let mut sum = 0.0;
    for r in res {
        let i = r.index as usize;
        let tri = s.triangles[r.face as usize];
        let v =
            tri.map(|q| pose.rotation * Vector3::from(s.vertices[q as usize]) + pose.translation);
        let (col, row) = ((i % size) as f64 + 0.5, (i / size) as f64 + 0.5);
        let d = Vector3::new((col - k.cx) / k.fx, (row - k.cy) / k.fy, 1.0);
        let Some(b) = ray_plane_barycentrics(&v, &d) else {
            sum += 1.0;
            continue;
        };
        let uv = s.tri_uv[r.face as usize].expect("residual pixels are on mapped triangles");
        let mu = b[0] * uv[0][0] + b[1] * uv[1][0] + b[2] * uv[2][0];
        let nu = b[0] * uv[0][1] + b[1] * uv[1][1] + b[2] * uv[2][1];
        let (dm, dn) = (r.pred[0] - mu, wrap(r.pred[1] - nu));
        let x = (dm * dm + dn * dn) * inv_s2;
        sum += x / (1.0 + x);
    }
    let mut cost = sc.options.uv_weight * sum / sc.obs.count.max(1) as f64;
    if let (Some(ct), Some(sdf)) = (contour, sc.silhouette.as_ref()) {
        let inv_c2 = 1.0 / (ct.scale * ct.scale);
        let mut csum = 0.0;
        for x in ct.points {
            let y = pose.rotation * x + pose.translation;
            csum += contour_residual(sdf, k, &y).map_or(1.0, |(d, _)| {
                let xr = d * d * inv_c2;
                xr / (1.0 + xr)
            });
        }
        cost += ct.weight * csum / ct.points.len().max(1) as f64;
    }
    if let Some(dp) = sc.options.depth {
        cost += dp.cost((pose.rotation * s.region_centroid + pose.translation).z);
    }
    if use_prior && let Some(p) = sc.prior {
        cost += sc.options.prior_weight * p.cost(&pose.rotation, s.side());
    }
    cost
}

fn level(
    sc: &mut Scorer<'_>,
    pose: &mut Pose,
    scale: f64,
    contour_scale: f64,
    tolerance: f64,
    opts: &RefineOptions,
    iterations: &mut usize,
) -> Result<(), InferError> {
    let centroid = sc.scene.region_centroid;
    let mut lambda = 1e-3;
    for _ in 0..opts.iterations_per_level {
        sc.render_view(pose)?;
        let res: Vec<Residual> = sc
            .mapped
            .iter()
            .filter(|p| sc.obs.visible[p.index as usize])
            .map(|p| {
                let i = p.index as usize;
                Residual {
                    index: p.index,
                    face: p.face,
                    pred: [sc.obs.mu[i] as f64, sc.obs.nu[i] as f64],
                }
            })
            .collect();
        let points =
            if opts.silhouette_weight > 0.0 && contour_scale > 0.0 && sc.silhouette.is_some() {
                contour_points(sc, pose)
            } else {
                Vec::new()
            };
        let contour = (!points.is_empty()).then_some(ContourTerm {
            points: &points,
            weight: opts.silhouette_weight,
            scale: contour_scale,
        });
        let contour = contour.as_ref();
        let Some(lin) = linearise(sc, pose, scale, opts.use_prior, contour) else {
            return Ok(());
        };
        let current = model_cost(sc, &res, pose, scale, opts.use_prior, contour);
        let mut accepted = false;
        while lambda < 1e8 {
            let mut a = lin.h;
            for i in 0..6 {
                a[(i, i)] += lambda * lin.h[(i, i)].max(1e-12);
            }
            let Some(ch) = Cholesky::new(a) else {
                lambda *= 10.0;
                continue;
            };
            let delta = -ch.solve(&lin.g);
            let Some(trial) = apply(pose, &centroid, &delta) else {
                lambda *= 10.0;
                continue;
            };
            if model_cost(sc, &res, &trial, scale, opts.use_prior, contour) < current {
                *pose = trial;
                lambda = (lambda / 10.0).max(1e-9);
                accepted = true;
                *iterations += 1;
                let rot = Vector3::new(delta[0], delta[1], delta[2]).norm();
                let tr = Vector3::new(delta[3], delta[4], delta[5]).norm();
                if rot < tolerance && tr < tolerance {
                    return Ok(());
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            return Ok(());
        }
    }
    Ok(())
}

/// The object points seen at the contour pixels of the last render (`crate::silhouette`): each
/// pixel's ray meets its triangle's plane, `X = Rᵀ(s d − t)` as in [`linearise`].
fn contour_points(sc: &Scorer<'_>, pose: &Pose) -> Vec<Vector3<f64>> {
    let s = sc.scene;
    let k = &sc.camera;
    let size = sc.obs.size;
    let mut region = vec![false; size * size];
    let mut face = vec![0u32; size * size];
    for px in &sc.mapped {
        region[px.index as usize] = true;
        face[px.index as usize] = px.face;
    }
    let rt = pose.rotation.matrix().transpose();
    crate::silhouette::contour_pixels(&region, size)
        .into_iter()
        .filter_map(|i| ray_hit(s, k, pose, face[i], i, size).map(|h| rt * h.wv))
        .collect()
}

/// Where crop pixel `i`'s ray `s·d` (d_z = 1) meets the plane of triangle `face` at `pose`
/// (camera frame, `n = R m` its unscaled normal): `s = (m·X₀ + n·t)/(n·d)`, `W = s d − t`, so the
/// object point is `Rᵀ W`. `None` when the ray grazes the plane.
struct RayHit {
    d: Vector3<f64>,
    n: Vector3<f64>,
    nd: f64,
    wv: Vector3<f64>,
}

fn ray_hit(
    s: &MappedScene,
    k: &Intrinsics,
    pose: &Pose,
    face: u32,
    i: usize,
    size: usize,
) -> Option<RayHit> {
    let tri = s.triangles[face as usize];
    let xo = tri.map(|v| Vector3::from(s.vertices[v as usize]));
    let m = (xo[1] - xo[0]).cross(&(xo[2] - xo[0]));
    let n = pose.rotation * m;
    let (col, row) = ((i % size) as f64 + 0.5, (i / size) as f64 + 0.5);
    let d = Vector3::new((col - k.cx) / k.fx, (row - k.cy) / k.fy, 1.0);
    let nd = n.dot(&d);
    if nd.abs() < 1e-12 * n.norm() {
        return None;
    }
    let sd = (m.dot(&xo[0]) + n.dot(&pose.translation)) / nd;
    Some(RayHit {
        d,
        n,
        nd,
        wv: d * sd - pose.translation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic Jacobian of a pixel's (μ, ν) against central differences of the exact
    /// ray–plane intersection.
    #[test]
    fn analytic_uv_jacobian_matches_finite_differences() {
        let xo = [
            Vector3::new(1.0, 0.2, 0.3),
            Vector3::new(2.1, 0.4, -0.2),
            Vector3::new(1.3, 1.7, 0.5),
        ];
        let uv = [[0.1, 0.2], [0.5, 0.3], [0.2, 0.7]];
        let e = nalgebra::Matrix3x2::from_columns(&[xo[1] - xo[0], xo[2] - xo[0]]);
        let dm = nalgebra::Matrix2::new(
            uv[1][0] - uv[0][0],
            uv[2][0] - uv[0][0],
            uv[1][1] - uv[0][1],
            uv[2][1] - uv[0][1],
        );
        let gf = dm * (e.transpose() * e).try_inverse().unwrap() * e.transpose();
        let centroid = Vector3::new(1.4, 0.8, 0.2);
        let pose = Pose::new(
            Rotation3::from_euler_angles(0.3, -0.5, 0.9),
            Vector3::new(0.4, -0.3, 400.0),
        );
        let d = Vector3::new(0.001, -0.0005, 1.0);
        // (μ, ν) where the ray s·d meets the triangle's plane, from the barycentric coordinates.
        let uv_at = |p: &Pose| -> [f64; 2] {
            let v = xo.map(|x| p.rotation * x + p.translation);
            let (e1, e2) = (v[1] - v[0], v[2] - v[0]);
            let pv = d.cross(&e2);
            let det = e1.dot(&pv);
            let tv = -v[0];
            let b1 = tv.dot(&pv) / det;
            let b2 = d.dot(&tv.cross(&e1)) / det;
            let b = [1.0 - b1 - b2, b1, b2];
            [0, 1].map(|q| b[0] * uv[0][q] + b[1] * uv[1][q] + b[2] * uv[2][q])
        };
        let r = pose.rotation.matrix();
        let t = pose.translation;
        let m = (xo[1] - xo[0]).cross(&(xo[2] - xo[0]));
        let n = r * m;
        let nd = n.dot(&d);
        let sd = (m.dot(&xo[0]) + n.dot(&t)) / nd;
        let wv = d * sd - t;
        let a = wv.cross(&n) / nd;
        let c = pose.rotation * centroid + t;
        let dx_dt = r.transpose() * (d * n.transpose() / nd - Matrix3::identity());
        let dx_dw = r.transpose() * (d * a.transpose() + skew(&wv)) + dx_dt * skew(&(c - t));
        let jw = gf * dx_dw;
        let jt = gf * dx_dt;
        for k in 0..6 {
            let h = if k < 3 { 1e-6 } else { 1e-4 };
            let mut dp = Vector6::zeros();
            dp[k] = h;
            let plus = uv_at(&apply(&pose, &centroid, &dp).unwrap());
            let minus = uv_at(&apply(&pose, &centroid, &(-dp)).unwrap());
            for q in 0..2 {
                let fd = (plus[q] - minus[q]) / (2.0 * h);
                let an = if k < 3 { jw[(q, k)] } else { jt[(q, k - 3)] };
                assert!(
                    (fd - an).abs() < 1e-4 * (1.0 + an.abs()),
                    "param {k} channel {q}: fd {fd} analytic {an}"
                );
            }
        }
    }

    /// The contour residual's analytic row against central differences, with a linear D.
    #[test]
    fn analytic_contour_jacobian_matches_finite_differences() {
        let k = Intrinsics {
            fx: 900.0,
            fy: 880.0,
            cx: 31.0,
            cy: 33.5,
            width: 64,
            height: 64,
        };
        let pose = Pose::new(
            Rotation3::from_euler_angles(0.2, 0.4, -0.7),
            Vector3::new(0.6, -0.2, 45.0),
        );
        let centroid = Vector3::new(0.9, 0.3, -0.4);
        let x = Vector3::new(1.3, -0.8, 0.5);
        let grad = [0.6, -0.8];
        let r_at = |p: &Pose| {
            let y = p.rotation * x + p.translation;
            grad[0] * (k.fx * y.x / y.z + k.cx) + grad[1] * (k.fy * y.y / y.z + k.cy)
        };
        let y = pose.rotation * x + pose.translation;
        let c = pose.rotation * centroid + pose.translation;
        let row = contour_row(&k, &y, &c, grad);
        for q in 0..6 {
            let h = if q < 3 { 1e-6 } else { 1e-5 };
            let mut dp = Vector6::zeros();
            dp[q] = h;
            let fd = (r_at(&apply(&pose, &centroid, &dp).unwrap())
                - r_at(&apply(&pose, &centroid, &(-dp)).unwrap()))
                / (2.0 * h);
            assert!(
                (fd - row[q]).abs() < 1e-5 * (1.0 + row[q].abs()),
                "param {q}: fd {fd} analytic {}",
                row[q]
            );
        }
    }
}
