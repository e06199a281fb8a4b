//! Atlas correspondence for a patient's own ossicles segmentation.
//!
//! The pipeline needs the patient's ossicles mesh in the atlas's vertex order and triangles,
//! so that the (μ, ν) map computed once on the atlas applies to it. A user's segmentation (3D
//! Slicer, ITK-SNAP, a threshold and marching cubes) comes in its own topology and CT frame, and
//! may be a left ear. [`fit_atlas`] brings the atlas-topology [`Template`] onto it:
//!
//! 1. [`prepare`]: units, closed manifold surface, the ossicles kept and stray voxels dropped;
//! 2. [`align`]: a global similarity alignment with no initial guess (principal frames under
//!    every sign choice, mirrored for the other ear, each refined by similarity ICP, [`icp`]);
//! 3. [`deform`]: a smooth non-rigid fit (a coherent displacement field, narrowed step by step);
//! 4. [`report`]: surface distance both ways, the stretch of every triangle, folds, verdict.
//!
//! The result has the template's vertex order and triangles, in the patient's CT frame. A fit
//! that folds a triangle, lies more than [`report::MAX_MEAN_DISTANCE_MM`] from the surface or
//! stretches the template beyond [`report::MAX_MEDIAN_STRETCH`] (not an ossicles chain)
//! is refused ([`FitError::Rejected`]). [`cache::ensure_atlas_correspondence`] is the entry the
//! pose commands use: fit on the fly, cached by the mesh's content. [`synthetic`] makes
//! CT-like segmentations of a mesh for the tests and the measurements.

pub mod align;
pub mod cache;
pub mod deform;
mod error;
pub mod geometry;
pub mod icp;
pub mod moments;
pub mod prepare;
pub mod report;
pub mod smooth;
pub mod surface;
pub mod synthetic;
pub mod template;

use std::time::Instant;

use incusreg_mesh::Mesh;
use serde::Serialize;

pub use align::Side;
pub use cache::{AtlasMesh, Correspondence, ensure_atlas_correspondence};
pub use deform::DeformOptions;
pub use error::FitError;
pub use geometry::Similarity;
pub use report::FitReport;
pub use template::{Template, mean_shape};

use crate::report::{
    DeformationSummary, InputSummary, MAX_MEAN_DISTANCE_MM, MAX_MEDIAN_STRETCH, MAX_P95_STRETCH,
    TemplateSummary, Timings,
};
use crate::surface::Surface;

/// How to fit.
#[derive(Debug, Clone, Serialize)]
pub struct FitOptions {
    /// Which ear, relative to the template.
    pub side: Side,
    /// Multiplies the patient's coordinates to reach millimetres.
    pub scale: f64,
    /// Similarity-ICP iterations of the final alignment.
    pub icp_iterations: usize,
    /// Patient vertices (strided) that pull on the template, in ICP and in the deformation.
    pub patient_samples: usize,
    /// Taubin λ|μ pairs applied to the segmentation first (0 by default: not shown to help;
    /// not measured in docs/fit_atlas.md).
    pub smoothing_iterations: usize,
    pub deform: DeformOptions,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            side: Side::Auto,
            scale: 1.0,
            icp_iterations: 40,
            patient_samples: 4000,
            smoothing_iterations: 0,
            deform: DeformOptions::default(),
        }
    }
}

/// A fit: the template deformed onto the patient, in the patient's frame.
#[derive(Debug, Clone)]
pub struct Fit {
    /// The template's vertex order and triangles, positions in the patient's CT frame (mm).
    pub mesh: Mesh,
    /// The similarity-aligned template before the non-rigid part (the baseline), same frame.
    pub similarity_mesh: Mesh,
    pub report: FitReport,
}

impl Fit {
    /// The fitted mesh coloured by its distance to the segmentation `patient` (as given to
    /// [`fit_atlas`], multiplied by `scale`): green on it, red from [`MAX_MEAN_DISTANCE_MM`].
    pub fn overlay(&self, patient: &Mesh, scale: f64) -> Mesh {
        let surface = Surface::from_parts(
            patient
                .vertices
                .iter()
                .map(|p| p.map(|x| x * scale))
                .collect(),
            patient.triangles.clone(),
        );
        let mut coloured = self.mesh.clone();
        coloured.colors = Some(report::distance_colours(&self.mesh, &surface));
        coloured
    }
}

/// Fit `template` to the patient's segmentation `patient`.
///
/// Errors: [`FitError::Input`] for a mesh that cannot be fitted (open, non-manifold, no volume,
/// wrong units, a single bone), [`FitError::Rejected`] with the report when the fit folds
/// triangles or stays farther than [`MAX_MEAN_DISTANCE_MM`] from the surface.
pub fn fit_atlas(
    patient: &Mesh,
    template: &Template,
    options: &FitOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Fit, FitError> {
    let t_start = Instant::now();
    let mut timings = Timings::default();
    let prepared = prepare::prepare_patient(patient, options.scale, template.moments.volume)?;
    let dropped = prepared.components.iter().filter(|c| !c.kept).count();
    if dropped > 0 {
        let kept = prepared.components.len() - dropped;
        let largest_dropped = prepared
            .components
            .iter()
            .filter(|c| !c.kept)
            .map(|c| c.volume_mm3)
            .fold(0.0, f64::max);
        progress(&format!(
            "{} components: kept the {} largest ({:.1} mm³), left out {dropped} smaller \
             (stray voxels?, the largest of them {largest_dropped:.3} mm³)",
            prepared.components.len(),
            if kept == 1 {
                "one".to_string()
            } else {
                kept.to_string()
            },
            prepared.moments.volume,
        ));
    }
    // The fit follows the segmentation without its voxel staircase; its distances are then
    // measured against the segmentation as given.
    let patient_surface = Surface::new(&prepared.mesh);
    let smoothed = smooth::taubin(&prepared.mesh, options.smoothing_iterations);
    let p = &smoothed;
    let smoothed_surface = Surface::new(p);
    let samples = icp::strided(&p.vertices, options.patient_samples);
    let sample_normals = icp::strided(
        &deform::vertex_normals(&p.vertices, &p.triangles, 1.0),
        options.patient_samples,
    );
    timings.prepare = ms(t_start);

    let t = Instant::now();
    progress(&format!(
        "aligning the template ({} vertices) to the segmentation ({} vertices), side {}",
        template.mesh.num_vertices(),
        p.num_vertices(),
        options.side.name()
    ));
    let alignment = align::align(
        &template.surface,
        &template.moments,
        &smoothed_surface,
        &prepared.moments,
        &samples,
        options.side,
        options.icp_iterations,
    );
    let sim = alignment.transform;
    timings.align = ms(t);

    let t = Instant::now();
    // The deformation runs in the template's frame, so it does not depend on the CT frame.
    let inv = sim.inverse();
    let patient_in_template = Surface::from_parts(inv.apply_all(&p.vertices), p.triangles.clone());
    // Normals are carried by the rotation alone; a reflection also flips the winding's.
    let mirror_sign = if inv.is_mirror() { -1.0 } else { 1.0 };
    let samples_in_template: Vec<([f64; 3], [f64; 3])> = samples
        .iter()
        .zip(&sample_normals)
        .map(|(&q, &nq)| {
            let r = inv.rotation * nalgebra::Vector3::from(nq);
            (inv.apply(q), [r.x, r.y, r.z])
        })
        .collect();
    let deformed = deform::deform(
        &template.mesh,
        &patient_in_template,
        mirror_sign,
        &samples_in_template,
        &options.deform,
        progress,
    );
    timings.deform = ms(t);

    let t = Instant::now();
    progress("measuring the fit");
    let mesh = Mesh {
        vertices: sim.apply_all(&deformed.vertices),
        triangles: template.mesh.triangles.clone(),
        normals: None,
        colors: None,
    };
    let similarity_mesh = Mesh {
        vertices: sim.apply_all(&template.mesh.vertices),
        triangles: template.mesh.triangles.clone(),
        normals: None,
        colors: None,
    };
    let (stretch, folded) = report::stretch(&template.mesh, &deformed.vertices);
    let distance = report::surface_distance(&mesh, &patient_surface);
    timings.report = ms(t);
    timings.total = ms(t_start);
    let worst_mean = distance
        .fit_to_patient
        .mean
        .max(distance.patient_to_fit.mean);
    let problem = if !folded.is_empty() {
        Some(format!("{} triangles folded", folded.len()))
    } else if worst_mean.is_nan() || worst_mean > MAX_MEAN_DISTANCE_MM {
        Some(format!(
            "the fit stays {worst_mean:.3} mm from the segmentation on average (limit \
             {MAX_MEAN_DISTANCE_MM} mm)"
        ))
    } else if stretch.median_sigma_max > MAX_MEDIAN_STRETCH
        || stretch.p95_sigma_max > MAX_P95_STRETCH
    {
        Some(format!(
            "the template had to be stretched {:.2}x (median) / {:.2}x (95th percentile) to \
             cover the segmentation (limits {MAX_MEDIAN_STRETCH} / {MAX_P95_STRETCH}): it does \
             not look like an ossicles chain",
            stretch.median_sigma_max, stretch.p95_sigma_max
        ))
    } else {
        None
    };
    let report = FitReport {
        verdict: problem
            .as_ref()
            .map_or_else(|| "ok".to_string(), |p| format!("failed: {p}")),
        input: InputSummary {
            vertices: patient.num_vertices(),
            triangles: patient.num_triangles(),
            scale_applied: prepared.scale_applied,
            volume_mm3: prepared.moments.volume,
            components: prepared.components.clone(),
            dropped_components: dropped,
        },
        similarity: (&sim).into(),
        alignment,
        surface_distance_mm: distance,
        stretch,
        folds: folded.len(),
        folded_triangles: folded,
        deformation: DeformationSummary {
            options: options.deform.clone(),
            level_distance_mm: deformed.level_distance_mm,
            level_folds: deformed.level_folds,
            final_width_mm: options.deform.widths_mm[deformed.widths_used - 1],
        },
        template: TemplateSummary {
            name: template.name.clone(),
            vertices: template.mesh.num_vertices(),
            triangles: template.mesh.num_triangles(),
        },
        timings_ms: timings,
    };
    let fit = Fit {
        mesh,
        similarity_mesh,
        report,
    };
    match problem {
        Some(p) => Err(FitError::Rejected {
            message: format!("the atlas fit is not usable: {p}"),
            fit: Box::new(fit),
        }),
        None => Ok(fit),
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
