//! EPnP: Lepetit, Moreno-Noguer and Fua, "EPnP: An Accurate O(n) Solution to the PnP Problem",
//! IJCV 81(2), 2009.
//!
//! Every object point is written as a barycentric combination of 4 control points (3 for a planar
//! target, §3.4) chosen from the points' principal axes (§3.1). The projections give the linear
//! system `M x = 0` in the 12 (9) camera coordinates of the control points (Eq. 7); its solution is
//! a combination of the N ≤ 4 right singular vectors of M with the smallest singular values
//! (Eq. 8), the eigenvectors of the 12×12 `MᵀM`. The weights β come from the control points'
//! mutual distances, which a rigid motion keeps (Eq. 10–13), refined by Gauss–Newton (§3.5). The
//! candidate with the least reprojection error wins (§3.3).
//!
//! Image points are passed as normalised coordinates `K⁻¹ (u, v, 1)` so that `M` is well scaled
//! whatever the focal length; the reprojection error used to choose between candidates is measured
//! back in pixels through `fx`, `fy`.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, SymmetricEigen, Vector2, Vector3, Vector4};

use crate::pose::nearest_rotation;
use crate::{PnpError, Pose};

/// Relative size of the smallest principal variance below which the points count as coplanar
/// and the planar (3 control point) formulation is used: barycentric coordinates along an axis
/// with so little spread would only amplify rounding noise.
const PLANAR_RATIO: f64 = 1e-10;
/// Points on which the EPnP candidates (N = 1..4) are compared.
const SELECT_POINTS: usize = 128;
/// Relative size of the second principal variance below which the points are collinear: the
/// rotation about their line is then unobservable.
const COLLINEAR_RATIO: f64 = 1e-10;

/// Principal-axis frame of a point set: centroid, axes (columns, descending variance), variances.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PrincipalFrame {
    pub centroid: Vector3<f64>,
    pub axes: Matrix3<f64>,
    /// Eigenvalues of `Σ (p − c)(p − c)ᵀ / n`, descending.
    pub variances: Vector3<f64>,
}

/// Errors when the covariance overflows (points too far apart for f64 squares).
pub(crate) fn principal_frame(points: &[Vector3<f64>]) -> Result<PrincipalFrame, PnpError> {
    let n = points.len() as f64;
    let centroid = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        cov += d * d.transpose();
    }
    cov /= n;
    let eig = symmetric_eigen(cov).ok_or_else(|| {
        PnpError::InvalidInput("the object points' spread overflows (coordinates too large)".into())
    })?;
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = Matrix3::from_columns(&[
        eig.eigenvectors.column(order[0]).into_owned(),
        eig.eigenvectors.column(order[1]).into_owned(),
        eig.eigenvectors.column(order[2]).into_owned(),
    ]);
    let variances = Vector3::new(
        eig.eigenvalues[order[0]].max(0.0),
        eig.eigenvalues[order[1]].max(0.0),
        eig.eigenvalues[order[2]].max(0.0),
    );
    Ok(PrincipalFrame {
        centroid,
        axes,
        variances,
    })
}

/// The eigen-decomposition of a symmetric matrix with finite entries, with a bounded number of
/// iterations (see [`crate::MAX_DECOMPOSITION_ITERATIONS`]); `None` otherwise.
fn symmetric_eigen<D>(m: nalgebra::OMatrix<f64, D, D>) -> Option<SymmetricEigen<f64, D>>
where
    D: nalgebra::Dim + nalgebra::DimSub<nalgebra::U1>,
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<D, D>
        + nalgebra::allocator::Allocator<nalgebra::DimDiff<D, nalgebra::U1>>
        + nalgebra::allocator::Allocator<D>,
{
    if !m.iter().all(|x| x.is_finite()) {
        return None;
    }
    SymmetricEigen::try_new(m, f64::EPSILON, crate::MAX_DECOMPOSITION_ITERATIONS)
}

/// Reject point sets no PnP solver can use: coincident or collinear points.
pub(crate) fn check_configuration(frame: &PrincipalFrame) -> Result<(), PnpError> {
    let v = frame.variances;
    let scale = frame.centroid.norm().max(1.0);
    if v[0].is_nan() || v[0] <= (1e-12 * scale).powi(2) {
        return Err(PnpError::Degenerate("the object points coincide".into()));
    }
    if v[1] <= COLLINEAR_RATIO * v[0] {
        return Err(PnpError::Degenerate(
            "the object points are collinear: the rotation about their line is unobservable".into(),
        ));
    }
    Ok(())
}

/// Whether EPnP would use its planar (3 control point) formulation for these points.
pub(crate) fn is_planar(frame: &PrincipalFrame) -> bool {
    frame.variances[2] <= PLANAR_RATIO * frame.variances[0]
}

/// EPnP on object points `obj` (any frame) and normalised image points `img`; returns the pose
/// `X_cam = R X_obj + t` of the candidate with the least reprojection error in pixels.
///
/// Errors: fewer than 4 points, coincident or collinear points, or no candidate with the points
/// in front of the camera.
pub fn epnp(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    fx: f64,
    fy: f64,
) -> Result<Pose, PnpError> {
    let n = obj.len();
    if n < 4 || img.len() != n {
        return Err(PnpError::TooFewPoints {
            needed: 4,
            got: n.min(img.len()),
        });
    }
    let frame = principal_frame(obj)?;
    check_configuration(&frame)?;
    let planar = is_planar(&frame);
    let m = if planar { 3 } else { 4 };
    let dim = 3 * m;

    // §3.1: c₀ at the centroid, the others one standard deviation along the principal axes.
    let mut cw = [Vector3::zeros(); 4];
    let mut inv_sd = [0.0; 3];
    cw[0] = frame.centroid;
    for k in 1..m {
        let sd = frame.variances[k - 1].sqrt();
        cw[k] = frame.centroid + frame.axes.column(k - 1) * sd;
        inv_sd[k - 1] = 1.0 / sd;
    }

    // Eq. 7 summed as MᵀM = Σᵢ (αᵢαᵢᵀ) ⊗ Bᵢ with Bᵢ = [[1,0,−u],[0,1,−v],[−u,−v,u²+v²]]: the two
    // rows of point i are (αᵢⱼ, 0, −αᵢⱼu) and (0, αᵢⱼ, −αᵢⱼv) over j. Accumulating the four
    // weighted moments of αᵢαᵢᵀ costs O(m²) per point instead of O((3m)²).
    let mut s1 = [[0.0; 4]; 4];
    let mut su = [[0.0; 4]; 4];
    let mut sv = [[0.0; 4]; 4];
    let mut sw = [[0.0; 4]; 4];
    for (p, q) in obj.iter().zip(img) {
        let a = barycentric(p, &frame, &inv_sd, m);
        let (u, v) = (q.x, q.y);
        let w = u * u + v * v;
        for j in 0..m {
            for k in j..m {
                let aa = a[j] * a[k];
                s1[j][k] += aa;
                su[j][k] += aa * u;
                sv[j][k] += aa * v;
                sw[j][k] += aa * w;
            }
        }
    }
    let mut mtm = DMatrix::<f64>::zeros(dim, dim);
    for j in 0..m {
        for k in j..m {
            let b = [
                [s1[j][k], 0.0, -su[j][k]],
                [0.0, s1[j][k], -sv[j][k]],
                [-su[j][k], -sv[j][k], sw[j][k]],
            ];
            for r in 0..3 {
                for c in 0..3 {
                    mtm[(3 * j + r, 3 * k + c)] = b[r][c];
                    mtm[(3 * k + c, 3 * j + r)] = b[r][c];
                }
            }
        }
    }

    // Eq. 8: the kernel basis, the eigenvectors of MᵀM with the smallest eigenvalues.
    let eig = symmetric_eigen(mtm).ok_or_else(|| {
        PnpError::InvalidInput(
            "EPnP's system overflows (image or object coordinates too large)".into(),
        )
    })?;
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let n_kernel = if planar { 3 } else { 4 };
    let kernel: Vec<DVector<f64>> = order[..n_kernel]
        .iter()
        .map(|&i| eig.eigenvectors.column(i).into_owned())
        .collect();

    // Differences of the kernel vectors between control-point pairs and the world distances they
    // must reproduce (Eq. 10).
    let pairs: Vec<(usize, usize)> = (0..m)
        .flat_map(|a| (a + 1..m).map(move |b| (a, b)))
        .collect();
    let dv: Vec<Vec<Vector3<f64>>> = pairs
        .iter()
        .map(|&(a, b)| {
            kernel
                .iter()
                .map(|v| {
                    Vector3::new(
                        v[3 * a] - v[3 * b],
                        v[3 * a + 1] - v[3 * b + 1],
                        v[3 * a + 2] - v[3 * b + 2],
                    )
                })
                .collect()
        })
        .collect();
    let rho: Vec<f64> = pairs
        .iter()
        .map(|&(a, b)| (cw[a] - cw[b]).norm_squared())
        .collect();

    // The candidates are told apart on at most SELECT_POINTS evenly strided points: their
    // reprojection errors differ by orders of magnitude, not by sampling noise.
    let stride = n.div_ceil(SELECT_POINTS);
    let (sel_obj, sel_img): (Vec<Vector3<f64>>, Vec<Vector2<f64>>) = if stride > 1 {
        (
            obj.iter().step_by(stride).copied().collect(),
            img.iter().step_by(stride).copied().collect(),
        )
    } else {
        (Vec::new(), Vec::new())
    };
    let (sel_obj, sel_img) = if stride > 1 {
        (&sel_obj[..], &sel_img[..])
    } else {
        (obj, img)
    };
    let mut best: Option<(f64, Pose)> = None;
    for n_beta in 1..=n_kernel {
        let Some(beta0) = initial_betas(n_beta, &dv, &rho) else {
            continue;
        };
        let beta = gauss_newton_betas(beta0, n_beta, &dv, &rho);
        let Some(pose) = pose_from_betas(&beta, &kernel, &cw, m) else {
            continue;
        };
        let err = reprojection_sq(sel_obj, sel_img, &pose, fx, fy);
        if err.is_finite() && best.as_ref().is_none_or(|(e, _)| err < *e) {
            best = Some((err, pose));
        }
    }
    best.map(|(_, p)| p).ok_or_else(|| {
        PnpError::NoSolution("EPnP found no pose with the points in front of the camera".into())
    })
}

/// Barycentric coordinates of `p` with respect to the control points of `frame` (Eq. 1–2).
#[inline]
fn barycentric(p: &Vector3<f64>, frame: &PrincipalFrame, inv_sd: &[f64; 3], m: usize) -> [f64; 4] {
    let d = p - frame.centroid;
    let mut a = [0.0; 4];
    let mut sum = 0.0;
    for k in 1..m {
        a[k] = frame.axes.column(k - 1).dot(&d) * inv_sd[k - 1];
        sum += a[k];
    }
    a[0] = 1.0 - sum;
    a
}

/// Initial β for a kernel of dimension `n_beta` from the distance constraints (§3.3).
///
/// N = 1: β = Σ‖v‖‖c‖ / Σ‖v‖² in closed form. N = 2 and (non-planar) N = 3: the linearisation
/// over the products βᵢβⱼ solved by least squares (Eq. 13). The largest N has more products than
/// constraints (10 > 6, or 6 > 3 for a planar target): there, as in the authors' code, only the
/// products β₁βⱼ are kept, the others set to zero, and Gauss–Newton recovers the rest.
fn initial_betas(n_beta: usize, dv: &[Vec<Vector3<f64>>], rho: &[f64]) -> Option<[f64; 4]> {
    let n_pairs = rho.len();
    let mut beta = [0.0; 4];
    if n_beta == 1 {
        let (mut num, mut den) = (0.0, 0.0);
        for (d, r) in dv.iter().zip(rho) {
            let l = d[0].norm();
            num += l * r.sqrt();
            den += l * l;
        }
        if den <= 0.0 {
            return None;
        }
        beta[0] = num / den;
        return Some(beta);
    }
    let full_linearisation = n_beta * (n_beta + 1) / 2 <= n_pairs;
    // Columns: the products βᵢβⱼ (i ≤ j) used by this approximation.
    let products: Vec<(usize, usize)> = if full_linearisation {
        (0..n_beta)
            .flat_map(|j| (0..=j).map(move |i| (i, j)))
            .collect()
    } else {
        (0..n_beta).map(|j| (0, j)).collect()
    };
    let mut l = DMatrix::<f64>::zeros(n_pairs, products.len());
    for (row, d) in dv.iter().enumerate() {
        for (col, &(i, j)) in products.iter().enumerate() {
            l[(row, col)] = if i == j {
                d[i].dot(&d[i])
            } else {
                2.0 * d[i].dot(&d[j])
            };
        }
    }
    // Least squares by the normal equations (at most 6 unknowns, well scaled: the entries are
    // squared control-point distances of the kernel vectors); SVD only if they are singular.
    if !l.iter().all(|x| x.is_finite()) {
        return None;
    }
    let b = DVector::from_column_slice(rho);
    let lt = l.transpose();
    let x = match (&lt * &l).cholesky() {
        Some(ch) => ch.solve(&(&lt * &b)),
        None => l
            .try_svd(
                true,
                true,
                f64::EPSILON,
                crate::MAX_DECOMPOSITION_ITERATIONS,
            )?
            .solve(&b, 1e-14)
            .ok()?,
    };
    let get = |i: usize, j: usize| {
        products
            .iter()
            .position(|&p| p == (i.min(j), i.max(j)))
            .map(|c| x[c])
    };
    let b11 = get(0, 0)?;
    // The overall sign is fixed later by cheirality; normalise so that β₁βⱼ products are read
    // with b₁₁ > 0.
    let s = if b11 < 0.0 { -1.0 } else { 1.0 };
    beta[0] = (s * b11).sqrt();
    if beta[0] == 0.0 {
        return None;
    }
    for k in 1..n_beta {
        if full_linearisation {
            let bkk = s * get(k, k)?;
            let b1k = s * get(0, k)?;
            beta[k] = bkk.max(0.0).sqrt() * b1k.signum();
        } else {
            beta[k] = s * get(0, k)? / beta[0];
        }
    }
    beta.iter().all(|b| b.is_finite()).then_some(beta)
}

/// Gauss–Newton on β minimising Σ (‖Σₖ βₖ Δvₖ‖² − ‖Δc‖²)² over the control-point pairs (§3.5),
/// over β₁..β_k.
fn gauss_newton_betas(
    mut beta: [f64; 4],
    k: usize,
    dv: &[Vec<Vector3<f64>>],
    rho: &[f64],
) -> [f64; 4] {
    let cost = |b: &[f64; 4]| -> f64 {
        dv.iter()
            .zip(rho)
            .map(|(d, r)| {
                let e: Vector3<f64> = (0..k).map(|i| d[i] * b[i]).sum();
                (e.norm_squared() - r).powi(2)
            })
            .sum()
    };
    let mut c = cost(&beta);
    for _ in 0..10 {
        // Unused β (beyond k) get an identity block so the 4×4 system stays regular.
        let mut jtj = Matrix4::<f64>::zeros();
        let mut jtr = Vector4::<f64>::zeros();
        for i in k..4 {
            jtj[(i, i)] = 1.0;
        }
        for (d, r) in dv.iter().zip(rho) {
            let e: Vector3<f64> = (0..k).map(|i| d[i] * beta[i]).sum();
            let res = e.norm_squared() - r;
            let mut grad = Vector4::zeros();
            for i in 0..k {
                grad[i] = 2.0 * e.dot(&d[i]);
            }
            jtr += grad * res;
            jtj += grad * grad.transpose();
        }
        let Some(step) = jtj.cholesky().map(|c| c.solve(&jtr)) else {
            break;
        };
        let mut trial = beta;
        for i in 0..k {
            trial[i] -= step[i];
        }
        let ct = cost(&trial);
        if ct.is_nan() || ct >= c {
            break;
        }
        let done = c - ct <= 1e-15 * c;
        beta = trial;
        c = ct;
        if done {
            break;
        }
    }
    beta
}

/// Camera control points from β, then the rigid motion between the control points in the two
/// frames. Because c₀ is the centroid and the others lie along the principal axes, the
/// cross-covariance of all n points Σ (pᶜ − p̄ᶜ)(pʷ − p̄ʷ)ᵀ equals n Σⱼ (cᶜⱼ − cᶜ₀)(cʷⱼ − cʷ₀)ᵀ,
/// so the absolute orientation of the n points (Horn / Umeyama) costs O(1).
fn pose_from_betas(
    beta: &[f64; 4],
    kernel: &[DVector<f64>],
    cw: &[Vector3<f64>; 4],
    m: usize,
) -> Option<Pose> {
    let mut cc = [Vector3::zeros(); 4];
    for (j, c) in cc.iter_mut().enumerate().take(m) {
        for (b, v) in beta.iter().zip(kernel) {
            *c += Vector3::new(v[3 * j], v[3 * j + 1], v[3 * j + 2]) * *b;
        }
    }
    // Cheirality: the centroid (c₀) must be in front of the camera; the kernel's sign is arbitrary.
    if cc[0].z < 0.0 {
        for c in cc.iter_mut() {
            *c = -*c;
        }
    }
    let mut h = Matrix3::zeros();
    for j in 1..m {
        h += (cc[j] - cc[0]) * (cw[j] - cw[0]).transpose();
    }
    let rotation = nearest_rotation(&h)?;
    let translation = cc[0] - rotation * cw[0];
    translation
        .iter()
        .all(|x| x.is_finite())
        .then(|| Pose::new(rotation, translation))
}

/// Sum of squared reprojection errors in pixels; infinite when a point is not in front of the
/// camera.
pub(crate) fn reprojection_sq(
    obj: &[Vector3<f64>],
    img: &[Vector2<f64>],
    pose: &Pose,
    fx: f64,
    fy: f64,
) -> f64 {
    let r = pose.rotation.matrix();
    let t = pose.translation;
    let mut sum = 0.0;
    for (p, q) in obj.iter().zip(img) {
        let c = r * p + t;
        if c.z <= 0.0 {
            return f64::INFINITY;
        }
        let iz = 1.0 / c.z;
        let du = fx * (c.x * iz - q.x);
        let dv = fy * (c.y * iz - q.y);
        sum += du * du + dv * dv;
    }
    sum
}
