//! Similarity ICP, symmetric and trimmed.
//!
//! Each iteration pairs every template sample with its closest point on the patient's surface
//! and every patient sample with its closest point on the (transformed) template, drops the
//! worst `TRIM` of the pairs (partial segmentations, stray bits), and solves the similarity in
//! closed form (Umeyama). Pairing both ways keeps the scale honest: template-to-patient pairs
//! alone let a shrunken template sit inside a thick segmentation, patient-to-template pairs
//! alone the reverse (Besl & McKay 1992 for ICP; the symmetric variant as in Rusinkiewicz &
//! Levoy 2001, §3).

use rayon::prelude::*;

use crate::geometry::{Similarity, umeyama};
use crate::surface::Surface;

/// Fraction of the pairs, the farthest, left out of each fit.
pub const TRIM: f64 = 0.1;

/// The result of [`similarity_icp`].
#[derive(Debug, Clone, Copy)]
pub struct IcpResult {
    pub transform: Similarity,
    /// Mean distance of the kept pairs at the end (mm): the hypothesis score.
    pub score: f64,
    pub iterations: usize,
}

/// Refine `init` (template → patient) by symmetric trimmed similarity ICP.
///
/// `template_samples` are points of the template (template frame), `patient_samples` points of
/// the patient (patient frame); `mirror` fixes the determinant of the rotation.
pub fn similarity_icp(
    template: &Surface,
    template_samples: &[[f64; 3]],
    patient: &Surface,
    patient_samples: &[[f64; 3]],
    init: Similarity,
    max_iterations: usize,
) -> IcpResult {
    let mirror = init.is_mirror();
    let mut s = init;
    let mut score = f64::INFINITY;
    let mut iterations = 0;
    for it in 0..max_iterations {
        iterations = it + 1;
        let inv = s.inverse();
        // (template point, patient point, distance in the patient frame)
        let mut pairs: Vec<([f64; 3], [f64; 3], f64)> = template_samples
            .par_iter()
            .map(|&x| {
                let c = patient.closest(s.apply(x));
                (x, c.point, c.distance)
            })
            .collect();
        pairs.par_extend(patient_samples.par_iter().map(|&y| {
            let c = template.closest(inv.apply(y));
            (c.point, y, c.distance * s.scale)
        }));
        let mut d: Vec<f64> = pairs.iter().map(|p| p.2).collect();
        let keep = ((1.0 - TRIM) * d.len() as f64).ceil() as usize;
        let keep = keep.clamp(3.min(d.len()), d.len());
        let cut = if keep < d.len() {
            *d.select_nth_unstable_by(keep - 1, f64::total_cmp).1
        } else {
            f64::INFINITY
        };
        let kept: Vec<&([f64; 3], [f64; 3], f64)> = pairs.iter().filter(|p| p.2 <= cut).collect();
        let new_score = kept.iter().map(|p| p.2).sum::<f64>() / kept.len().max(1) as f64;
        let src: Vec<[f64; 3]> = kept.iter().map(|p| p.0).collect();
        let dst: Vec<[f64; 3]> = kept.iter().map(|p| p.1).collect();
        let Some(next) = umeyama(&src, &dst, None, mirror) else {
            break;
        };
        let step = (next.translation - s.translation).norm()
            + (next.rotation - s.rotation).norm() * 5.0
            + (next.scale / s.scale - 1.0).abs() * 5.0;
        s = next;
        let converged = (score - new_score).abs() < 1e-5 || step < 1e-5;
        score = new_score;
        if converged {
            break;
        }
    }
    IcpResult {
        transform: s,
        score,
        iterations,
    }
}

/// Every `stride`-th point, enough for about `target` samples (index order, so the choice does
/// not depend on where the mesh lies).
pub fn strided(points: &[[f64; 3]], target: usize) -> Vec<[f64; 3]> {
    let stride = points.len().div_ceil(target.max(1)).max(1);
    points.iter().step_by(stride).copied().collect()
}
