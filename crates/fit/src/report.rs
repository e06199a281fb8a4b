//! What a fit reports: how close it lies to the patient's surface both ways, how much each
//! triangle was stretched, whether any folded, and the verdict.

use incusreg_mesh::Mesh;
use serde::Serialize;

use crate::align::Alignment;
use crate::deform::DeformOptions;
use crate::geometry::{SimilarityJson, cross, dot, norm, sub};
use crate::prepare::ComponentInfo;
use crate::surface::Surface;

/// A fit farther than this from the patient's surface (mean, either way) is not used (mm).
pub const MAX_MEAN_DISTANCE_MM: f64 = 0.3;

/// A fit whose triangles are stretched more than this (median of σ₁, template → fit) has not
/// found an ossicles chain like the template's: a cube of the ossicles' volume is covered at a
/// median of 1.9-2.1 without a fold, while the 18 fits of the generated test set (built-in
/// template) stay at or below 1.11 (docs/fit_atlas.md).
pub const MAX_MEDIAN_STRETCH: f64 = 1.5;
/// The same at the 95th percentile of σ₁ (the test set: at most 1.59; the cube 3.5-4.4).
pub const MAX_P95_STRETCH: f64 = 2.5;

/// Mean, 95th percentile and maximum of a set of distances (mm).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct DistanceStats {
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
}

impl DistanceStats {
    pub fn of(d: &[f64]) -> DistanceStats {
        if d.is_empty() {
            return DistanceStats {
                mean: f64::NAN,
                p95: f64::NAN,
                max: f64::NAN,
            };
        }
        let mut s = d.to_vec();
        s.sort_by(f64::total_cmp);
        DistanceStats {
            mean: s.iter().sum::<f64>() / s.len() as f64,
            p95: percentile(&s, 0.95),
            max: *s.last().expect("non-empty"),
        }
    }
}

/// The `q` quantile of sorted values (linear interpolation between order statistics).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let x = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (x - lo as f64)
}

/// Surface distances both ways (mm).
#[derive(Debug, Clone, Serialize)]
pub struct SurfaceDistance {
    /// From each fitted vertex to the patient's surface.
    pub fit_to_patient: DistanceStats,
    /// From each patient vertex to the fitted surface.
    pub patient_to_fit: DistanceStats,
}

/// The local stretch of the fit: per triangle the singular values σ₁ ≥ σ₂ of the linear map
/// that takes the template's triangle to the fitted one (in the template's frame, so the global
/// scale is not counted). σ₁σ₂ is the area change, σ₁/σ₂ the anisotropy.
#[derive(Debug, Clone, Serialize)]
pub struct Stretch {
    pub median_sigma_max: f64,
    pub p95_sigma_max: f64,
    pub max_sigma_max: f64,
    pub p05_sigma_min: f64,
    pub min_sigma_min: f64,
    pub p95_anisotropy: f64,
    pub max_anisotropy: f64,
    /// `[σ₁, σ₂]` for every triangle, atlas order.
    pub per_triangle: Vec<[f64; 2]>,
}

/// The whole report of one fit.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    /// `ok`, or `failed: <why>`.
    pub verdict: String,
    pub input: InputSummary,
    pub alignment: Alignment,
    /// Template → patient similarity (before the non-rigid part).
    pub similarity: SimilarityJson,
    pub surface_distance_mm: SurfaceDistance,
    pub stretch: Stretch,
    /// Triangles whose orientation flipped against the template's (or collapsed).
    pub folds: usize,
    pub folded_triangles: Vec<u32>,
    pub deformation: DeformationSummary,
    pub template: TemplateSummary,
    pub timings_ms: Timings,
}

#[derive(Debug, Clone, Serialize)]
pub struct InputSummary {
    pub vertices: usize,
    pub triangles: usize,
    pub scale_applied: f64,
    pub volume_mm3: f64,
    pub components: Vec<ComponentInfo>,
    /// Components left out (stray voxels), said on stderr too.
    pub dropped_components: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct DeformationSummary {
    pub options: DeformOptions,
    pub level_distance_mm: Vec<f64>,
    pub level_folds: Vec<usize>,
    /// The narrowest width kept (mm): the schedule stops before a width that folds triangles.
    pub final_width_mm: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TemplateSummary {
    pub name: String,
    pub vertices: usize,
    pub triangles: usize,
}

impl FitReport {
    /// The report in two lines for a terminal: the verdict and side, the surface distance both
    /// ways, the stretch, the folds and the time.
    pub fn summary(&self) -> String {
        let d = &self.surface_distance_mm;
        let st = &self.stretch;
        format!(
            "verdict {}; {} side; surface distance (mm, mean/p95/max) fit→segmentation \
             {:.3}/{:.3}/{:.3}, segmentation→fit {:.3}/{:.3}/{:.3}\n\
             stretch σmax median {:.2} p95 {:.2} max {:.2}, σmin p5 {:.2} min {:.2}; {} folded \
             triangles; {:.1} s",
            self.verdict,
            self.alignment.side.name(),
            d.fit_to_patient.mean,
            d.fit_to_patient.p95,
            d.fit_to_patient.max,
            d.patient_to_fit.mean,
            d.patient_to_fit.p95,
            d.patient_to_fit.max,
            st.median_sigma_max,
            st.p95_sigma_max,
            st.max_sigma_max,
            st.p05_sigma_min,
            st.min_sigma_min,
            self.folds,
            self.timings_ms.total / 1e3,
        )
    }
}

/// Time per stage (ms).
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Timings {
    pub prepare: f64,
    pub align: f64,
    pub deform: f64,
    pub report: f64,
    pub total: f64,
}

/// Stretch of every triangle of `fitted` against `template` (same triangles, same frame).
pub fn stretch(template: &Mesh, fitted: &[[f64; 3]]) -> (Stretch, Vec<u32>) {
    let mut per_triangle = Vec::with_capacity(template.num_triangles());
    let folded = folded_triangles(template, fitted);
    for tri in &template.triangles {
        let [a, b, c] = tri.map(|v| template.vertices[v as usize]);
        let [p, q, r] = tri.map(|v| fitted[v as usize]);
        let (e1, e2) = (sub(b, a), sub(c, a));
        let (g1, g2) = (sub(q, p), sub(r, p));
        let n0 = cross(e1, e2);
        // An orthonormal frame of the template triangle; the map's 3×2 matrix J takes the
        // triangle's 2D coordinates to the fitted edges: J = [g1 g2] [e1 e2]⁻¹ (2D).
        let l1 = norm(e1);
        if l1 <= 0.0 || norm(n0) <= 0.0 {
            per_triangle.push([f64::NAN, f64::NAN]);
            continue;
        }
        let u = e1.map(|x| x / l1);
        let w = cross(norm_vec(n0), u);
        let (x1, x2, y2) = (l1, dot(e2, u), dot(e2, w));
        // [e1 e2] in 2D = [[x1, x2], [0, y2]]; its inverse:
        let inv = [[1.0 / x1, -x2 / (x1 * y2)], [0.0, 1.0 / y2]];
        let col = |k: usize| -> [f64; 3] {
            std::array::from_fn(|d| g1[d] * inv[0][k] + g2[d] * inv[1][k])
        };
        let (j1, j2) = (col(0), col(1));
        // Singular values of J from its 2×2 Gram matrix JᵀJ.
        let (aa, bb, cc) = (dot(j1, j1), dot(j1, j2), dot(j2, j2));
        let tr = aa + cc;
        let det = (aa * cc - bb * bb).max(0.0);
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        let s1 = (tr / 2.0 + disc).sqrt();
        let s2 = (tr / 2.0 - disc).max(0.0).sqrt();
        per_triangle.push([s1, s2]);
    }
    let finite: Vec<&[f64; 2]> = per_triangle.iter().filter(|s| s[0].is_finite()).collect();
    let mut smax: Vec<f64> = finite.iter().map(|s| s[0]).collect();
    let mut smin: Vec<f64> = finite.iter().map(|s| s[1]).collect();
    let mut aniso: Vec<f64> = finite
        .iter()
        .map(|s| {
            if s[1] > 0.0 {
                s[0] / s[1]
            } else {
                f64::INFINITY
            }
        })
        .collect();
    smax.sort_by(f64::total_cmp);
    smin.sort_by(f64::total_cmp);
    aniso.sort_by(f64::total_cmp);
    (
        Stretch {
            median_sigma_max: percentile(&smax, 0.5),
            p95_sigma_max: percentile(&smax, 0.95),
            max_sigma_max: smax.last().copied().unwrap_or(f64::NAN),
            p05_sigma_min: percentile(&smin, 0.05),
            min_sigma_min: smin.first().copied().unwrap_or(f64::NAN),
            p95_anisotropy: percentile(&aniso, 0.95),
            max_anisotropy: aniso.last().copied().unwrap_or(f64::NAN),
            per_triangle,
        },
        folded,
    )
}

/// Triangles of `fitted` whose orientation flipped against `template`'s, or that collapsed.
pub fn folded_triangles(template: &Mesh, fitted: &[[f64; 3]]) -> Vec<u32> {
    template
        .triangles
        .iter()
        .enumerate()
        .filter(|(_, tri)| {
            let [a, b, c] = tri.map(|v| template.vertices[v as usize]);
            let [p, q, r] = tri.map(|v| fitted[v as usize]);
            let n0 = cross(sub(b, a), sub(c, a));
            let n1 = cross(sub(q, p), sub(r, p));
            dot(n0, n1) <= 0.0 || norm(n1) <= 1e-12 * norm(n0).max(1e-300)
        })
        .map(|(f, _)| f as u32)
        .collect()
}

fn norm_vec(v: [f64; 3]) -> [f64; 3] {
    let l = norm(v);
    v.map(|x| x / l)
}

/// Per-vertex colours of `fitted` by its distance to `patient`: green at 0, yellow at 0.15 mm,
/// red from 0.3 mm (the limit of a usable fit) on.
pub fn distance_colours(fitted: &Mesh, patient: &Surface) -> Vec<[u8; 3]> {
    fitted
        .vertices
        .iter()
        .map(|&p| {
            let t = (patient.closest(p).distance / MAX_MEAN_DISTANCE_MM).clamp(0.0, 1.0);
            let (r, g) = if t < 0.5 {
                (2.0 * t, 1.0)
            } else {
                (1.0, 2.0 * (1.0 - t))
            };
            [(255.0 * r).round() as u8, (255.0 * g).round() as u8, 0]
        })
        .collect()
}

/// Distances from `fitted` (atlas triangles) to `patient` and back, both in the patient frame.
pub fn surface_distance(fitted: &Mesh, patient: &Surface) -> SurfaceDistance {
    use rayon::prelude::*;
    let fit_surface = Surface::new(fitted);
    let there: Vec<f64> = fitted
        .vertices
        .par_iter()
        .map(|&p| patient.closest(p).distance)
        .collect();
    let back: Vec<f64> = patient
        .vertices
        .par_iter()
        .map(|&p| fit_surface.closest(p).distance)
        .collect();
    SurfaceDistance {
        fit_to_patient: DistanceStats::of(&there),
        patient_to_fit: DistanceStats::of(&back),
    }
}
