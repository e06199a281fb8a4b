//! A training-free region term that reads the frame itself: SRT3D's colour statistics along
//! correspondence lines normal to the projected contour of the patient's mesh (Stoiber,
//! Sundermeyer, Triebel, "SRT3D: A Sparse Region-Based 3D Object Tracking Approach for the Real
//! World", IJCV 2022; the authors' released parameters where the paper leaves a value open).
//!
//! The pose refinement of `crate::refine` compares renders with the coordinate-map network's
//! outputs only, so it inherits the network's errors (between two re-views 0.3° apart its pose
//! differs by 2–13°, docs/video.md). This term compares the mesh's silhouette with the frame's
//! colours:
//!
//! 1. `histogram`: foreground / background colour histograms (32³ RGB bins), learnt at a known
//!    pose (the tracker's acquisition) and blended in with a learning rate after every tracked
//!    frame, give each pixel a posterior of being the object;
//! 2. `contour` (the default) or `edges` (the tracker's): the contour pixels of a silhouette
//!    rendered at the frame's resolution, or the mesh's occluding-contour edges seen through a
//!    coarse silhouette render, give contour points with their 3D points and outward normals at the current
//!    pose (instead of SRT3D's pre-rendered sparse viewpoint model);
//! 3. `lines`: along each normal, segments of s pixels and the smoothed step functions give the
//!    discrete posterior of where the contour lies, its mean and variance;
//! 4. `newton`: the Gaussian log-likelihood of the lines' positions, its analytic gradient and
//!    Hessian in the refinement's own pose variation (rotation about the centroid), and the
//!    Tikhonov-regularised Newton step, with an optional Gaussian anchor (the network's pose)
//!    as a second term;
//! 5. `joint`: that anchor set from the network's pose and PnP covariance with floors, the one
//!    refinement of the single-frame pipeline (`--refine region`) and the tracker.
//!
//! Coarse to fine as SRT3D: correspondence iterations at scales 5, 2, 2, 1, 1, … pixels a
//! segment, each re-rendering the contour and computing new lines, then a pose update on them
//! with the Gaussian slope (global). SRT3D follows it with a second, local update (the
//! distribution's own slope, SRT3D's local optimisation; `RegionOptions::updates_per_iteration` = 2): on the rendered
//! phantom at f = 50,000 px it added 0.2–0.6° of noise from the truth itself, so it is off.

mod contour;
mod edges;
mod histogram;
mod joint;
mod lines;
mod newton;
#[cfg(test)]
pub(crate) mod tests;

pub use contour::{ContourPoint, SilhouetteRenderer};
pub use histogram::ColourHistograms;
pub use joint::{Joined, JointOptions, join_network, refine_joint};
pub use newton::PoseAnchor;

use image::RgbImage;
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Matrix6, Vector3, Vector6};

use crate::InferError;
use crate::refine::apply;
use lines::{Line, StepFunction, correspondence_line};
use newton::{newton_step, normal_equations};

/// Where the region term's contour points come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContourSource {
    /// The contour pixels of the silhouette rendered at the pose (`contour.rs`), at the
    /// resolutions of `RegionOptions::silhouette_downscale` and `learn_downscale`.
    Rendered,
    /// The mesh's occluding-contour edges (`edges.rs`): points exactly on the projected
    /// silhouette, seen or not by a silhouette rendered at 1/`visibility_downscale` of the
    /// frame's resolution (the only render, for any scale).
    MeshEdges { visibility_downscale: u32 },
}

/// Settings of the region term (defaults: SRT3D's, from the authors' released code, except the
/// Tikhonov weights, which are stated per px² of image motion; see the fields).
#[derive(Debug, Clone, PartialEq)]
pub struct RegionOptions {
    /// Correspondence lines (contour points) per iteration.
    pub lines: usize,
    /// Where the contour points come from.
    pub contour: ContourSource,
    /// Histogram bins per colour channel (a power of two, 2–64).
    pub histogram_bins: u32,
    /// Learning rates α_f, α_b of the histograms' update after each frame.
    pub learning_rate_foreground: f64,
    pub learning_rate_background: f64,
    /// Pixels next to the contour left out of the histograms, and how many are taken beyond them
    /// on each side (px).
    pub histogram_skip_px: f64,
    pub histogram_length_px: f64,
    /// α_h and s_h of the smoothed step function (s_h = 0: a step).
    pub step_amplitude: f64,
    pub step_slope: f64,
    /// F: segments the step function spans; D: positions of the contour posterior.
    pub function_length: usize,
    pub distribution_length: usize,
    /// Pixels a segment per correspondence iteration; later iterations use 1.
    pub scales: Vec<usize>,
    /// Frame pixels per pixel of the silhouette render, per correspondence iteration (paired
    /// with `scales`; later iterations use the last): a coarse iteration, whose segments span
    /// several pixels, finds its contour points on a coarser render (a render costs its window's
    /// pixels: the ossicles' silhouette spans about 1000 × 1000 px at f = 50,000 px).
    pub silhouette_downscale: Vec<u32>,
    /// The same for the render the histograms are learnt from.
    pub learn_downscale: u32,
    /// Correspondence iterations (each computes new lines; a change of scale or resolution
    /// renders the contour again, otherwise the last render's points are carried to the pose).
    pub iterations: usize,
    /// Find the contour anew at each change of scale (else only at a change of resolution: the
    /// mesh edges' points do not depend on the scale, and carried a fraction of a degree they
    /// stay on the contour).
    pub contour_per_scale: bool,
    /// Pose updates per correspondence iteration: the first global, the rest local.
    pub updates_per_iteration: usize,
    /// The local optimisation's learning rate (SRT3D's local optimisation).
    pub local_rate: f64,
    /// Lines whose object extent along the normal (inside or outside) is below this many
    /// segments are left out.
    pub min_continuous_segments: f64,
    /// Tikhonov weights λ_r, λ_t per px² of the image motion a unit of rotation (of the mesh's
    /// RMS radius) or lateral translation causes at the current pose: λ = w · (motion px per
    /// unit)², isotropic in translation. SRT3D's λ_r = 5,000 rad⁻² and λ_t = 500,000 m⁻² at RBOT's camera (f ≈ 650 px,
    /// objects of ≈ 7 cm at ≈ 0.6 m) are 0.9 and 0.4 per px²; stated so the same damping holds at
    /// f = 50,000 px and millimetres.
    pub tikhonov_rotation_px2: f64,
    pub tikhonov_translation_px2: f64,
    /// λ_z, the same along the optical axis (px² a millimetre of lateral motion causes, as
    /// `tikhonov_translation_px2`). SRT3D's isotropic weight (= λ_t) damps each step's depth
    /// change to almost nothing: a millimetre of depth moves the contour by a fraction of a pixel
    /// (f ρ / z²), so the depth stays where it started (the tracker's, whose anchor and filter
    /// hold it). A single frame's refinement, run to convergence over rounds, sets it near 0 and
    /// lets the silhouette's scale measure the depth.
    pub tikhonov_depth_px2: f64,
}

impl Default for RegionOptions {
    fn default() -> Self {
        RegionOptions {
            lines: 200,
            // The tracker takes the mesh's edges (`incusreg_track::RegionTracking`); a single
            // frame's `--refine region` keeps the rendered contour it was measured with: the
            // edges' sub-pixel positions also follow a coarse mesh's facets (a sphere meshed at
            // 7.5° against its smooth image turned the pose by 1.3°, the rendered contour by
            // < 0.5°), and on the phantom's 20 held-out views the two are alike (0.24° / 0.11 %
            // against 0.27° / 0.17 % end to end, docs/video.md).
            contour: ContourSource::Rendered,
            histogram_bins: 32,
            learning_rate_foreground: 0.2,
            learning_rate_background: 0.2,
            histogram_skip_px: 1.0,
            histogram_length_px: 18.0,
            step_amplitude: 0.36,
            step_slope: 0.0,
            function_length: 8,
            distribution_length: 12,
            scales: vec![5, 2, 2, 1],
            // The frame's own resolution throughout: rendering the coarse iterations' contours
            // at 1/4, 1/2, 1/2 (scales 5, 2, 2) took the follow test's median motion error from
            // 2.29° to 2.87° (tests/follow.rs, 2026-12-21).
            silhouette_downscale: vec![1],
            learn_downscale: 1,
            iterations: 7,
            contour_per_scale: true,
            // SRT3D's second, local update (the distribution's own slope) added 0.2–0.6° of noise
            // on the rendered phantom started at the truth (0.02° without it): one global update.
            updates_per_iteration: 1,
            local_rate: 1.3,
            min_continuous_segments: 6.0,
            tikhonov_rotation_px2: 0.9,
            tikhonov_translation_px2: 0.4,
            tikhonov_depth_px2: 0.4,
        }
    }
}

/// The outcome of [`RegionTerm::refine`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionRefined {
    pub pose: Pose,
    /// Lines of the last correspondence iteration (0: the term had nothing to say and `pose` is
    /// the start).
    pub lines: usize,
    /// The region term's information `Σ J Jᵀ/σ²` about the (ω, centroid) variation at the last
    /// linearisation (the anchor's excluded).
    pub information: Matrix6<f64>,
    /// RMS of the lines' `(d − μ)/σ` at the last linearisation, before its updates.
    pub rms_sigmas: f64,
    /// Correspondence iterations run.
    pub iterations: usize,
}

/// The region term of one object: its colour histograms, the silhouette renderer and settings.
#[derive(Debug, Clone)]
pub struct RegionTerm {
    options: RegionOptions,
    histograms: ColourHistograms,
    renderer: SilhouetteRenderer,
    step: StepFunction,
}

impl RegionTerm {
    /// Errors on settings out of range (named).
    pub fn new(options: RegionOptions) -> Result<RegionTerm, InferError> {
        let bad = |option: &'static str, value: String, expected: &'static str| {
            Err(InferError::InvalidOption {
                option,
                value,
                expected,
            })
        };
        let Some(histograms) = ColourHistograms::new(options.histogram_bins) else {
            return bad(
                "region histogram_bins",
                options.histogram_bins.to_string(),
                "a power of two from 2 to 64",
            );
        };
        if !(options.step_amplitude > 0.0 && options.step_amplitude < 0.5) {
            return bad(
                "region step_amplitude",
                crate::shown(options.step_amplitude),
                "a number in (0, 0.5)",
            );
        }
        for (name, r) in [
            (
                "region learning_rate_foreground",
                options.learning_rate_foreground,
            ),
            (
                "region learning_rate_background",
                options.learning_rate_background,
            ),
        ] {
            if !(0.0..=1.0).contains(&r) {
                return bad(name, crate::shown(r), "a rate in [0, 1]");
            }
        }
        if options.function_length < 2 || options.distribution_length < 2 || options.lines == 0 {
            return bad(
                "region lines",
                format!(
                    "{} lines, F = {}, D = {}",
                    options.lines, options.function_length, options.distribution_length
                ),
                "at least 1 line and F, D ≥ 2",
            );
        }
        let finite = [
            options.step_slope,
            options.local_rate,
            options.min_continuous_segments,
            options.tikhonov_rotation_px2,
            options.tikhonov_translation_px2,
            options.tikhonov_depth_px2,
            options.histogram_skip_px,
            options.histogram_length_px,
        ];
        if finite.iter().any(|x| !(x.is_finite() && *x >= 0.0))
            || options.scales.contains(&0)
            || options.silhouette_downscale.contains(&0)
            || options.learn_downscale == 0
            || matches!(
                options.contour,
                ContourSource::MeshEdges {
                    visibility_downscale: 0
                }
            )
        {
            return bad(
                "region",
                format!("{options:?}"),
                "finite, non-negative weights and lengths, and scales and downscales ≥ 1",
            );
        }
        let step = StepFunction::new(
            options.function_length,
            options.step_amplitude,
            options.step_slope,
        );
        Ok(RegionTerm {
            options,
            histograms,
            renderer: SilhouetteRenderer::new(),
            step,
        })
    }

    pub fn options(&self) -> &RegionOptions {
        &self.options
    }

    pub fn histograms(&self) -> &ColourHistograms {
        &self.histograms
    }

    /// Learn the colour histograms from `frame` with the mesh at `pose` (the first call sets
    /// them, later ones blend at the learning rates). Ok(false) when the contour gave no pixel on
    /// one of the sides (nothing learnt).
    pub fn learn(
        &mut self,
        frame: &RgbImage,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        k: &Intrinsics,
        pose: &Pose,
    ) -> Result<bool, InferError> {
        check_frame(frame, k)?;
        let points = contour_points(
            &mut self.renderer,
            &self.options,
            vertices,
            triangles,
            k,
            pose,
            self.options.learn_downscale,
        )?;
        Ok(self.learn_from(frame, &points))
    }

    /// [`RegionTerm::learn`] from the contour points of `run`'s last iteration carried to `pose`
    /// instead of the contour found anew there (a pose a fraction of a degree from the run's).
    /// Ok(false) as `learn`.
    pub fn learn_from_run(
        &mut self,
        frame: &RgbImage,
        run: &RegionRun,
        k: &Intrinsics,
        pose: &Pose,
    ) -> Result<bool, InferError> {
        check_frame(frame, k)?;
        let points: Vec<ContourPoint> = run.points.iter().filter_map(|p| p.at(k, pose)).collect();
        Ok(self.learn_from(frame, &points))
    }

    /// The histograms learnt from the pixels along `points`' normals, with the options' lengths
    /// and rates.
    fn learn_from(&mut self, frame: &RgbImage, points: &[ContourPoint]) -> bool {
        let o = &self.options;
        self.histograms.learn(
            frame,
            points,
            o.histogram_skip_px,
            o.histogram_length_px,
            o.learning_rate_foreground,
            o.learning_rate_background,
        )
    }

    /// Refine `init` on the frame's colours (module documentation), rotating about `centroid`
    /// (object frame); `anchor` adds a Gaussian term on the pose. Errors when the histograms have
    /// not been learnt, on a frame of another size than the camera's, or on invalid mesh input.
    #[allow(clippy::too_many_arguments)]
    pub fn refine(
        &mut self,
        frame: &RgbImage,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        k: &Intrinsics,
        init: &Pose,
        centroid: &Vector3<f64>,
        anchor: Option<&PoseAnchor>,
    ) -> Result<RegionRefined, InferError> {
        let mut run = self.start(frame, k, init)?;
        let all = self.options.iterations;
        self.iterate(
            &mut run, frame, vertices, triangles, k, centroid, all, anchor,
        )?;
        Ok(run.out)
    }

    /// A refinement from `init` that runs in parts ([`RegionTerm::iterate`]): the tracker runs
    /// the first iterations without the network's anchor while the network runs, and the last
    /// with it. Errors as [`RegionTerm::refine`].
    pub fn start(
        &self,
        frame: &RgbImage,
        k: &Intrinsics,
        init: &Pose,
    ) -> Result<RegionRun, InferError> {
        check_frame(frame, k)?;
        if !self.histograms.is_learnt() {
            return Err(InferError::InvalidInput(
                "the region term's colour histograms have not been learnt from a frame".into(),
            ));
        }
        Ok(RegionRun {
            out: RegionRefined {
                pose: *init,
                lines: 0,
                information: Matrix6::zeros(),
                rms_sigmas: f64::NAN,
                iterations: 0,
            },
            points: Vec::new(),
            rendered: (0, 0),
            next: 0,
            stopped: false,
        })
    }

    /// Run `run`'s correspondence iterations up to `until` (of `RegionOptions::iterations`),
    /// rotating about `centroid`, with `anchor` in these iterations' steps. A run that stopped
    /// (an iteration found too few lines) stays where it stopped.
    #[allow(clippy::too_many_arguments)]
    pub fn iterate(
        &mut self,
        run: &mut RegionRun,
        frame: &RgbImage,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        k: &Intrinsics,
        centroid: &Vector3<f64>,
        until: usize,
        anchor: Option<&PoseAnchor>,
    ) -> Result<(), InferError> {
        check_frame(frame, k)?;
        let o = self.options.clone();
        let radius = rms_radius(vertices, centroid);
        let mut pose = run.out.pose;
        while run.next < until.min(o.iterations) && !run.stopped {
            let it = run.next;
            run.next += 1;
            let scale = o.scales.get(it).copied().unwrap_or(1);
            let downscale = o
                .silhouette_downscale
                .get(it)
                .or(o.silhouette_downscale.last())
                .copied()
                .unwrap_or(1);
            // One render a scale and resolution; within it the points are carried to the
            // current pose.
            let key = (if o.contour_per_scale { scale } else { 0 }, downscale);
            let carried: Vec<ContourPoint> = if key != run.rendered {
                run.rendered = key;
                run.points = contour_points(
                    &mut self.renderer,
                    &o,
                    vertices,
                    triangles,
                    k,
                    &pose,
                    downscale,
                )?;
                run.points.clone()
            } else {
                run.points.iter().filter_map(|p| p.at(k, &pose)).collect()
            };
            let lines: Vec<Line> = carried
                .iter()
                .filter_map(|p| {
                    correspondence_line(
                        frame,
                        &self.histograms,
                        p,
                        scale,
                        &self.step,
                        o.distribution_length,
                        o.min_continuous_segments,
                    )
                })
                .collect();
            if lines.len() < 6 {
                run.stopped = true;
                break;
            }
            run.out.iterations = it + 1;
            for u in 0..o.updates_per_iteration.max(1) {
                let local = (u > 0).then_some(o.local_rate);
                let normal = normal_equations(&lines, k, &pose, centroid, local);
                if u == 0 {
                    run.out.lines = normal.lines;
                    run.out.information = normal.information;
                    run.out.rms_sigmas = rms_sigmas(&lines, k, &pose);
                }
                if normal.lines < 6 {
                    break;
                }
                let tikhonov = tikhonov(&o, k, &pose, centroid, radius);
                let e = anchor.map(|a| (a, a.residual(&pose, centroid)));
                let Some(step) = newton_step(&normal, &tikhonov, e) else {
                    break;
                };
                match apply(&pose, centroid, &step) {
                    Some(p) => pose = p,
                    None => break,
                }
            }
        }
        run.out.pose = pose;
        Ok(())
    }
}

/// A region refinement under way ([`RegionTerm::start`]): its pose and figures so far, and the
/// contour points of its last render.
#[derive(Debug, Clone)]
pub struct RegionRun {
    out: RegionRefined,
    points: Vec<ContourPoint>,
    /// The (scale, or 0 without `contour_per_scale`; downscale) the points were found at.
    rendered: (usize, u32),
    /// The next correspondence iteration.
    next: usize,
    stopped: bool,
}

impl RegionRun {
    /// The pose and figures so far.
    pub fn refined(&self) -> &RegionRefined {
        &self.out
    }
}

/// The contour points at `pose` from the options' source (`downscale`: the rendered source's
/// resolution).
fn contour_points(
    renderer: &mut SilhouetteRenderer,
    o: &RegionOptions,
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    k: &Intrinsics,
    pose: &Pose,
    downscale: u32,
) -> Result<Vec<ContourPoint>, InferError> {
    match o.contour {
        ContourSource::Rendered => {
            renderer.contour(vertices, triangles, k, pose, o.lines, downscale)
        }
        ContourSource::MeshEdges {
            visibility_downscale,
        } => {
            renderer.contour_from_edges(vertices, triangles, k, pose, o.lines, visibility_downscale)
        }
    }
}

fn check_frame(frame: &RgbImage, k: &Intrinsics) -> Result<(), InferError> {
    if frame.width() != k.width || frame.height() != k.height {
        return Err(InferError::InvalidInput(format!(
            "the frame is {}×{} but the camera {}×{}",
            frame.width(),
            frame.height(),
            k.width,
            k.height
        )));
    }
    Ok(())
}

/// RMS distance of the vertices from `centroid` (mm).
fn rms_radius(vertices: &[[f64; 3]], centroid: &Vector3<f64>) -> f64 {
    let n = vertices.len().max(1) as f64;
    (vertices
        .iter()
        .map(|v| (Vector3::from(*v) - centroid).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt()
}

/// `diag(λ_r I₃, λ_t I₃)` at `pose` from the per-px² weights (RegionOptions).
fn tikhonov(
    o: &RegionOptions,
    k: &Intrinsics,
    pose: &Pose,
    centroid: &Vector3<f64>,
    radius: f64,
) -> Vector6<f64> {
    let z = (pose.rotation * centroid + pose.translation).z.max(1e-6);
    let px_per_mm = 0.5 * (k.fx + k.fy) / z;
    let lr = o.tikhonov_rotation_px2 * (px_per_mm * radius).powi(2);
    // Isotropic in translation, as SRT3D's: along the optical axis a millimetre moves the contour
    // by only the change of scale it causes (f ρ/z² px, 0.25 px at the phantom's 883 mm), which
    // the lines' sub-pixel noise cannot resolve, so the weight holds the depth (the anchor moves
    // it).
    let lt = o.tikhonov_translation_px2 * px_per_mm.powi(2);
    let lz = o.tikhonov_depth_px2 * px_per_mm.powi(2);
    Vector6::new(lr, lr, lr, lt, lt, lz)
}

/// RMS of `(d − μ)/σ` over the lines at `pose`.
fn rms_sigmas(lines: &[Line], k: &Intrinsics, pose: &Pose) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for l in lines {
        if let Some(d) = newton::line_position(l, k, pose) {
            s += (d - l.mean).powi(2) / l.variance;
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}
