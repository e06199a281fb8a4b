//! The smooth non-rigid fit: a coherent displacement field (Myronenko & Song, "Point Set
//! Registration: Coherent Point Drift", TPAMI 2010) driven by closest points both ways, its
//! kernel narrowed step by step.
//!
//! The template's vertices move as `y = t + v(t)`, `v(x) = Σₖ G(x, cₖ) wₖ` with the Gaussian
//! kernel `G(x, c) = exp(−|x − c|² / 2β²)` over `m` centres `cₖ` spread over the template
//! (farthest-point sampling: the low-rank field of CPD §5's fast variant). As in CPD (eq. 19
//! with the motion-coherence regulariser of eq. 18), the field minimises
//!
//! `E(W) = Σᵢ aᵢ |tᵢ + (K W)ᵢ − uᵢ|² + λ tr(Wᵀ G_c W)`,   K = G(tᵢ, cₖ), G_c = G(cₖ, cₗ),
//!
//! a ridge problem solved exactly: `(Kᵀ A K + λ G_c) W = Kᵀ A (U − T)`. Where CPD weighs every
//! pair by a Gaussian mixture's posterior, this takes hard closest-point pairs both ways (the
//! ICP variant): each template vertex's closest point on the patient (`aᵢ` = 1), and each
//! patient sample's nearest template vertex, which adds its weight and its target to that
//! vertex's row (so the template is pulled into every part of the patient, not only the parts
//! nearest to it). A displacement that is smooth in 3D (not just along the surface) moves both
//! sides of a thin process together and keeps triangles from folding; the schedule of widths
//! β from wide to narrow plays the stiffness schedule of non-rigid ICP (Amberg et al., CVPR
//! 2007): first the bones' proportions, then their detail.

use incusreg_mesh::Mesh;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::Serialize;

use crate::geometry::{add, cross, dot, norm, sub};
use crate::surface::Surface;

/// The schedule and weights of the field.
#[derive(Debug, Clone, Serialize)]
pub struct DeformOptions {
    /// Kernel widths β, wide to narrow (mm, template frame).
    pub widths_mm: Vec<f64>,
    /// Closest-point iterations at each width.
    pub iterations_per_width: usize,
    /// λ, the smoothness weight (CPD eq. 18).
    pub smoothness: f64,
    /// Kernel centres m.
    pub centres: usize,
    /// Weight of the patient-to-template pairs relative to the template-to-patient ones (per
    /// template vertex, whatever the number of patient samples).
    pub patient_weight: f64,
}

impl Default for DeformOptions {
    fn default() -> Self {
        DeformOptions {
            widths_mm: vec![3.0, 2.0, 1.5, 1.0, 0.7],
            iterations_per_width: 4,
            smoothness: 1.0,
            centres: 300,
            patient_weight: 1.0,
        }
    }
}

/// The deformed template and what each width did.
#[derive(Debug, Clone)]
pub struct Deformed {
    /// Vertex positions, template order, template frame.
    pub vertices: Vec<[f64; 3]>,
    /// Per width: the mean template-to-patient distance after its last iteration (mm).
    pub level_distance_mm: Vec<f64>,
    /// Per width: triangles folded after it.
    pub level_folds: Vec<usize>,
    /// Widths whose result was kept (the schedule stops before a width that folds).
    pub widths_used: usize,
}

/// `m` centres spread over `points` by farthest-point sampling from point 0 (Gonzalez 1985).
pub fn farthest_points(points: &[[f64; 3]], m: usize) -> Vec<usize> {
    let m = m.min(points.len());
    if m == 0 {
        return Vec::new();
    }
    let d2 = |a: [f64; 3], b: [f64; 3]| {
        let d = sub(a, b);
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    };
    let mut chosen = vec![0usize];
    let mut nearest: Vec<f64> = points.iter().map(|&p| d2(p, points[0])).collect();
    while chosen.len() < m {
        let (i, _) = nearest
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("non-empty");
        chosen.push(i);
        let c = points[i];
        for (n, &p) in nearest.iter_mut().zip(points) {
            *n = n.min(d2(p, c));
        }
    }
    chosen
}

fn gaussian(rows: &[[f64; 3]], cols: &[[f64; 3]], beta: f64) -> DMatrix<f64> {
    let k = -0.5 / (beta * beta);
    DMatrix::from_fn(rows.len(), cols.len(), |i, j| {
        let d = sub(rows[i], cols[j]);
        (k * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])).exp()
    })
}

/// Pairs whose surfaces face more than this apart are left out (cos 60°): on a thin process
/// (the stapes crura, the malleus handle) the closest point of one side can lie on the other
/// side, and pulling it there would turn the process inside out.
const MIN_NORMAL_AGREEMENT: f64 = 0.5;

/// Area-weighted vertex normals of `vertices` under `triangles`, times `sign`, unit length.
pub fn vertex_normals(vertices: &[[f64; 3]], triangles: &[[u32; 3]], sign: f64) -> Vec<[f64; 3]> {
    let mut n = vec![[0.0; 3]; vertices.len()];
    for t in triangles {
        let [a, b, c] = t.map(|v| vertices[v as usize]);
        let f = cross(sub(b, a), sub(c, a));
        for &v in t {
            n[v as usize] = add(n[v as usize], f);
        }
    }
    n.into_iter()
        .map(|v| {
            let l = norm(v);
            if l > 0.0 { v.map(|x| sign * x / l) } else { v }
        })
        .collect()
}

/// Deform `template` (template frame) onto `patient` (already mapped into the template frame),
/// with `patient_samples` the patient points that pull on the template and their outward
/// normals. `patient_sign` makes the patient's winding normals outward (−1 when the mapping into
/// the template frame reflects).
pub fn deform(
    template: &Mesh,
    patient: &Surface,
    patient_sign: f64,
    patient_samples: &[([f64; 3], [f64; 3])],
    options: &DeformOptions,
    progress: &mut dyn FnMut(&str),
) -> Deformed {
    let t = &template.vertices;
    // The atlas's triangles are wound consistently, one way or the other.
    let template_sign = if crate::moments::signed_volume(template) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let n = t.len();
    let centre_idx = farthest_points(t, options.centres);
    let centres: Vec<[f64; 3]> = centre_idx.iter().map(|&i| t[i]).collect();
    let m = centres.len();
    let mut y = t.clone();
    let mut level_distance_mm = Vec::new();
    let mut level_folds = Vec::new();
    let mut fold_free: Option<Vec<[f64; 3]>> = None;
    // Per template vertex, whatever the sample count.
    let per_sample = options.patient_weight * n as f64 / patient_samples.len().max(1) as f64;
    for &beta in &options.widths_mm {
        progress(&format!("deforming: kernel width {beta} mm"));
        let k = gaussian(t, &centres, beta);
        let kt = k.transpose();
        let gc = gaussian(&centres, &centres, beta);
        let mut last = f64::NAN;
        for _ in 0..options.iterations_per_width {
            let normals = vertex_normals(&y, &template.triangles, template_sign);
            // Template → patient: each vertex towards its closest surface point, when the
            // surfaces there face the same way.
            let fwd: Vec<([f64; 3], f64, bool)> = y
                .par_iter()
                .zip(&normals)
                .map(|(&p, &np)| {
                    let c = patient.closest(p);
                    let nq = patient.face_normal(c.triangle);
                    let agree = patient_sign * dot(np, nq) >= MIN_NORMAL_AGREEMENT;
                    (c.point, c.distance, agree)
                })
                .collect();
            last = fwd.iter().map(|f| f.1).sum::<f64>() / n as f64;
            // Patient → template: each sample adds its pull to its nearest deformed vertex.
            let current = Surface::from_parts(y.clone(), Vec::new());
            let nearest: Vec<Option<u32>> = patient_samples
                .par_iter()
                .map(|&(q, nq)| {
                    let j = current.nearest_vertex(q).0;
                    (dot(normals[j as usize], nq) >= MIN_NORMAL_AGREEMENT).then_some(j)
                })
                .collect();
            let mut weight = vec![0.0; n];
            let mut rhs = DMatrix::<f64>::zeros(n, 3);
            for i in 0..n {
                if !fwd[i].2 {
                    continue;
                }
                weight[i] = 1.0;
                let d = sub(fwd[i].0, t[i]);
                for c in 0..3 {
                    rhs[(i, c)] = d[c];
                }
            }
            for (j, &(q, _)) in nearest.iter().zip(patient_samples) {
                let Some(j) = *j else { continue };
                let j = j as usize;
                weight[j] += per_sample;
                let d = sub(q, t[j]);
                for c in 0..3 {
                    rhs[(j, c)] += per_sample * d[c];
                }
            }
            let weights = DVector::from_vec(weight);
            // (Kᵀ A K + λ G_c) W = Kᵀ [A(U − T) summed per row as above]. `transpose() *`
            // goes through the blocked matrix product (nalgebra's `tr_mul` is a loop of dots).
            let mut weighted = k.clone();
            for (mut col, _) in weighted.column_iter_mut().zip(0..m) {
                col.component_mul_assign(&weights);
            }
            let mut a = &kt * &weighted;
            a += options.smoothness * &gc;
            let b = &kt * &rhs;
            let w = match a.clone().cholesky() {
                Some(ch) => ch.solve(&b),
                // G_c is positive definite for distinct centres; a tiny ridge covers round-off.
                None => {
                    let mut a = a;
                    for d in 0..m {
                        a[(d, d)] += 1e-9;
                    }
                    a.cholesky()
                        .map_or_else(|| DMatrix::zeros(m, 3), |ch| ch.solve(&b))
                }
            };
            let v = &k * &w;
            for i in 0..n {
                y[i] = [
                    t[i][0] + v[(i, 0)],
                    t[i][1] + v[(i, 1)],
                    t[i][2] + v[(i, 2)],
                ];
            }
        }
        level_distance_mm.push(last);
        let folds = crate::report::folded_triangles(template, &y).len();
        level_folds.push(folds);
        if folds > 0
            && let Some(previous) = fold_free.take()
        {
            // Narrower kernels only fold more: keep the narrowest fold-free fit.
            progress(&format!(
                "deforming: width {beta} mm folds {folds} triangles, keeping width {} mm",
                options.widths_mm[level_folds.len() - 2]
            ));
            y = previous;
            break;
        }
        if folds == 0 {
            fold_free = Some(y.clone());
        }
    }
    let widths_used = level_folds.iter().take_while(|&&f| f == 0).count().max(1);
    Deformed {
        vertices: y,
        level_distance_mm,
        level_folds,
        widths_used,
    }
}
