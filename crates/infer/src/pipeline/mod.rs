//! The pose pipeline: frame → (locator | mask | bbox) → zoomed crop → UNet → per-pixel
//! (visibility, μ, ν) → 3D points on the patient's mesh → robust PnP → (render-and-compare
//! selection and refinement) → pose with quality figures. One stage per file, run in order by
//! [`Estimator::estimate`]:
//!
//! 1. `locate`: where the incus is (the locator's blobs, a mask's largest component, a box);
//! 2. `network` (with `tta`): the zoomed crop and the coordinate-map network on it;
//! 3. `correspond`: visible pixels → (μ, ν) → 3D points;
//! 4. `solve`: robust PnP;
//! 5. `refinement`: hypotheses scored by render-and-compare, the best refined;
//! 6. `region` (with `refine = region`): the frame's colours along the mesh's contour.
//!
//! `patient` prepares a patient's mesh once, `frame` holds what a frame gives, `json` writes it,
//! `options` holds the settings.

#[cfg(test)]
mod amodal_tests;
mod atlas_fit;
mod correspond;
mod frame;
mod json;
mod locate;
mod network;
mod options;
mod patient;
mod refinement;
mod region;
mod solve;
#[cfg(test)]
mod tests;
mod tta;

use std::time::Instant;

use image::RgbImage;
use incusreg_pnp::{Intrinsics, PnpResult, Pose};

pub use atlas_fit::{AtlasFit, PreparedPatient, cache_dir_of};
pub use frame::{Correspondences, FrameEstimate, NotFound, Timings};
pub use locate::{Hint, Located, MIN_BLOB_SHARE, smallest_apparent_side_px};
pub use options::{EstimatorOptions, EstimatorSettings, PriorSource, RefineMode};
pub use patient::Patient;
pub use refinement::Refinement;
pub use region::{RegionStage, RegionSummary};

use crate::model::builtin;
use crate::prior::ViewingPrior;
use crate::score::DepthPrior;
use crate::select::{SelectInputs, SelectOptions, SelectResult};
use crate::trust::{self, SignalInputs, Trust};
use crate::{AtlasMap, Crop, InferError, ModelKind, ModelSource, Network};

/// The loaded networks and atlas map, reused over frames.
pub struct Estimator {
    coordmap: Network,
    locator: Option<Network>,
    locator_source: Option<ModelSource>,
    map: AtlasMap,
    map_origin: String,
    options: EstimatorOptions,
}

fn builtin_or(
    what: &'static str,
    bytes: Option<&'static [u8]>,
    option: &'static str,
) -> Result<ModelSource, InferError> {
    bytes
        .map(|bytes| ModelSource::Bytes {
            name: format!("built-in {what}"),
            bytes,
        })
        .ok_or(InferError::MissingBuiltin { what, option })
}

impl Estimator {
    /// The built-in coordinate-map model (models/coordmap.onnx at build time), or an error
    /// naming the option (`model`) that gives one.
    pub fn builtin_coordmap() -> Result<ModelSource, InferError> {
        builtin_or("coordmap model", builtin::COORDMAP_ONNX, "model")
    }

    pub fn builtin_locator() -> Result<ModelSource, InferError> {
        builtin_or("locator model", builtin::LOCATOR_ONNX, "locator")
    }

    /// The built-in atlas map (models/atlas_map.json at build time).
    pub fn builtin_map() -> Result<(AtlasMap, String), InferError> {
        let origin = "built-in atlas map".to_string();
        let bytes = builtin::ATLAS_MAP_JSON.ok_or(InferError::MissingBuiltin {
            what: "atlas map",
            option: "map",
        })?;
        Ok((AtlasMap::from_json(&origin, bytes)?, origin))
    }

    /// Load the coordinate-map network now; the locator is loaded on first use (a mask or bbox
    /// hint never needs it). `map` is the atlas map the network was trained on, with the name
    /// errors use for it.
    pub fn new(
        coordmap: &ModelSource,
        locator: Option<ModelSource>,
        map: (AtlasMap, String),
        options: EstimatorOptions,
    ) -> Result<Estimator, InferError> {
        let coordmap = Network::load(coordmap, ModelKind::CoordMap, &options.session)?;
        let (map, map_origin) = map;
        // The model's coordmap_id covers the mesh triangles too, so it is checked against each
        // patient's mesh in [`Estimator::prepare`].
        Ok(Estimator {
            coordmap,
            locator: None,
            locator_source: locator,
            map,
            map_origin,
            options,
        })
    }

    /// Load the locator now (to fail early, before a sequence starts).
    pub fn load_locator(&mut self) -> Result<(), InferError> {
        if self.locator.is_none() {
            let source = match &self.locator_source {
                Some(s) => s.clone(),
                None => Self::builtin_locator()?,
            };
            self.locator = Some(Network::load(
                &source,
                ModelKind::Locator,
                &self.options.session,
            )?);
        }
        Ok(())
    }

    /// Run the coordinate-map network on `n` normalised crops `[n, 3, S, S]`.
    pub fn run_coordmap(&mut self, input: &[f32], n: usize) -> Result<Vec<f32>, InferError> {
        self.coordmap.run(input, n)
    }

    pub fn coordmap_meta(&self) -> &crate::ModelMeta {
        &self.coordmap.meta
    }

    /// Where the locator came from (a file, or the built-in model), once it has been loaded: the
    /// locator runs only on frames without a mask or bbox.
    pub fn locator_origin(&self) -> Option<&str> {
        self.locator.as_ref().map(|l| l.origin())
    }

    pub fn map(&self) -> &AtlasMap {
        &self.map
    }

    pub fn options(&self) -> &EstimatorOptions {
        &self.options
    }

    /// Give the refinement a measured depth of the ossicles (or none); an error with refinement
    /// off, whose score the depth is a term of.
    pub fn set_depth(&mut self, depth: Option<DepthPrior>) -> Result<(), InferError> {
        match (self.options.refine.as_mut(), depth) {
            (Some(r), depth) => r.score.depth = depth,
            (None, Some(_)) => {
                return Err(InferError::NeedsRefinement {
                    option: "depth",
                    why: "the depth is a term of the refinement's score",
                });
            }
            (None, None) => {}
        }
        Ok(())
    }

    /// Put `options` in place of the estimator's (validated first) and return the ones it had: a
    /// driver over a video (the tracker) switches between an accuracy mode for acquisition and a
    /// fast mode for the frames it follows, with the networks loaded once.
    pub fn swap_options(
        &mut self,
        options: EstimatorOptions,
    ) -> Result<EstimatorOptions, InferError> {
        options.validate()?;
        Ok(std::mem::replace(&mut self.options, options))
    }

    /// The camera's working range (mm, the ossicles' centroid depth) the trust decision checks
    /// poses against; an error unless `0 < lo < hi`.
    pub fn set_working_range(&mut self, range_mm: [f64; 2]) -> Result<(), InferError> {
        let [lo, hi] = range_mm;
        if !(lo > 0.0 && lo < hi && hi.is_finite()) {
            return Err(InferError::InvalidInput(format!(
                "the working range {lo}–{hi} mm is not 0 < lo < hi"
            )));
        }
        self.options.working_range_mm = range_mm;
        Ok(())
    }

    /// The render-and-compare settings, to adjust after loading (`None` with refinement off).
    pub fn refine_options_mut(&mut self) -> Option<&mut SelectOptions> {
        self.options.refine.as_mut()
    }

    /// The viewing prior the pipeline ranks hypotheses with (see [`PriorSource`]).
    pub fn prior(&self) -> Option<ViewingPrior> {
        match self.options.prior {
            PriorSource::Model => self.coordmap.meta.viewing_prior,
            PriorSource::Given(p) => Some(p),
            PriorSource::Off => None,
        }
    }

    /// Estimate the incus pose in one frame.
    ///
    /// Errors are bad input (a frame of another size than the camera's or too small, a mask of
    /// another size); a frame where the incus is not found is an `Ok` with `outcome` `Err`.
    pub fn estimate(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        hint: Hint<'_>,
    ) -> Result<FrameEstimate, InferError> {
        self.estimate_probed(frame, patient, k, hint, &mut ())
    }

    /// [`Estimator::estimate`] with diagnostic hooks (see [`FrameProbe`]).
    pub fn estimate_probed(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        hint: Hint<'_>,
        probe: &mut dyn FrameProbe,
    ) -> Result<FrameEstimate, InferError> {
        self.estimate_deciding(frame, patient, k, hint, probe, true)
    }

    /// [`Estimator::estimate`] without its trust decision, for a caller that reports another
    /// pose than the estimate's own (a tracker's filtered pose) and decides the trust of that one
    /// with [`Estimator::trust_at`]: a decision on a pose nobody is shown would be a wasted
    /// render and a misleading `trusted`. With a pose its `trust` is untrusted, saying it was not
    /// decided; without one it is the reason there is none, as from [`Estimator::estimate`].
    pub fn estimate_undecided(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        hint: Hint<'_>,
    ) -> Result<FrameEstimate, InferError> {
        self.estimate_deciding(frame, patient, k, hint, &mut (), false)
    }

    fn estimate_deciding(
        &mut self,
        frame: &RgbImage,
        patient: &Patient,
        k: &Intrinsics,
        hint: Hint<'_>,
        probe: &mut dyn FrameProbe,
        decide_trust: bool,
    ) -> Result<FrameEstimate, InferError> {
        check_frame(frame, k, &hint)?;
        let (fw, fh) = frame.dimensions();
        // A frame smaller than the patch the network sees holds less than one crop of detail:
        // refused as bad input before any stage runs (a 10×10 frame used to end in "incus not
        // found").
        let (iw, ih) = (
            self.coordmap.meta.input_width,
            self.coordmap.meta.input_height,
        );
        if (fw as usize) < iw || (fh as usize) < ih {
            return Err(InferError::InvalidInput(format!(
                "the frame is {fw}×{fh} pixels, smaller than the model's {iw}×{ih} crop"
            )));
        }
        let start = Instant::now();
        let mut est = FrameEstimate::empty();
        let not_found = |mut est: FrameEstimate, reason: String| {
            est.trust = Trust::not_found(&reason);
            est.outcome = Err(NotFound { reason });
            est.timings.total = ms(start);
            Ok(est)
        };

        // A uniform frame (black: a covered lens, a dropped video frame) has no image to
        // register; the networks still see shapes in it (a 20,000² black PNG came back found).
        if let Some(colour) = uniform_colour(frame) {
            return not_found(
                est,
                format!("the frame is uniform (every pixel {colour:?}): no image to register"),
            );
        }

        // 1. Where is the incus?
        let t = Instant::now();
        let min_side = match (hint, &patient.scene) {
            (Hint::Locate, Some(s)) => {
                MIN_BLOB_SHARE * smallest_apparent_side_px(s, k, self.options.working_range_mm[1])
            }
            _ => 0.0,
        };
        let candidates = self.locate(frame, hint, min_side)?;
        est.timings.locate = if matches!(hint, Hint::Locate) {
            ms(t)
        } else {
            0.0
        };
        if !candidates.boxes.first().is_some_and(|b| b.overlaps(fw, fh)) {
            return not_found(est, hint.nothing_found(&candidates));
        }

        // 2. Zoomed crop of the full-resolution frame → UNet, on the first candidate the network
        // sees an incus in.
        let t = Instant::now();
        let mut kept = self.crop_first_seen(frame, &candidates.boxes)?;
        est.located = Located::of_rank(&candidates.blob_means, kept.rank);
        probe.network_output(&kept.crop, &mut kept.output)?;
        let crop = kept.crop;
        est.bbox = Some(kept.bbox);
        est.crop = Some(crop);
        est.timings.unet = ms(t);

        // 3. Per pixel: visible → (μ, ν) → 3D point; the pixel's centre → frame coordinates.
        let t = Instant::now();
        let allowed = correspond::allowed_pixels(&hint, &crop, crop.size);
        if let (true, Some(a)) = (self.options.mask_is_silhouette, &allowed) {
            correspond::impose_silhouette(&mut kept.output, a);
        }
        let seen = correspond::correspond(
            &kept.output,
            &crop,
            self.options.mask_threshold,
            allowed.as_deref(),
            patient,
        );
        est.mask_pixels = seen.mask_pixels;
        est.visible_bbox = seen.visible_bbox;
        est.correspondences = seen.correspondences;
        est.network_output = kept.output;
        est.timings.correspond = ms(t);
        if est.mask_pixels == 0 {
            return not_found(est, "the network sees no incus in the crop".into());
        }
        let n = est.correspondences.image.len();
        if n < 4 {
            let reason = format!(
                "only {n} usable correspondences ({} visible pixels; need at least 4)",
                est.mask_pixels
            );
            return not_found(est, reason);
        }

        // 4. Robust PnP.
        let t = Instant::now();
        est.outcome = solve::robust_pnp(&self.options, &est.correspondences, k, &crop)?;
        est.timings.pnp = ms(t);
        est.timings.total = ms(start);

        // 5. Render-and-compare selection and refinement.
        let t = Instant::now();
        if self.refine_frame(
            frame,
            patient,
            k,
            &crop,
            allowed.as_deref(),
            &mut est,
            probe,
        )? {
            est.timings.refine = ms(t);
            est.timings.total = ms(start);
        }

        // 6. The region term on the frame's own colours.
        let t = Instant::now();
        if self.region_frame(frame, patient, k, &mut est)? {
            est.timings.refine += ms(t);
            est.timings.total = ms(start);
        }

        // 7. May the pose be shown as right?
        // Undecided only where there is a pose to decide on elsewhere: without one the reason
        // it has none is the decision.
        est.trust = if decide_trust || est.outcome.is_err() {
            self.trust_of(&est, patient, k, allowed.as_deref(), None)?
        } else {
            Trust::undecided()
        };
        Ok(est)
    }

    /// The trust decision on `est` (made with `hint`) at `pose` instead of its own (a tracker's
    /// filtered pose, a smoothed one): the signals that depend on the pose (depth, the
    /// silhouette's agreement and size, the view against the prior) measured at `pose`, those of
    /// the fit (inliers, reprojection error, σ, margin) and the locator's the estimate's.
    pub fn trust_at(
        &self,
        est: &FrameEstimate,
        patient: &Patient,
        k: &Intrinsics,
        hint: Hint<'_>,
        pose: &Pose,
    ) -> Result<Trust, InferError> {
        let allowed = est
            .crop
            .and_then(|crop| correspond::allowed_pixels(&hint, &crop, crop.size));
        self.trust_of(est, patient, k, allowed.as_deref(), Some(pose))
    }

    /// The trust decision on a frame's estimate (`crate::trust`), at `pose` when given.
    fn trust_of(
        &self,
        est: &FrameEstimate,
        patient: &Patient,
        k: &Intrinsics,
        allowed: Option<&[bool]>,
        pose: Option<&Pose>,
    ) -> Result<Trust, InferError> {
        let (r, crop) = match (&est.outcome, &est.crop) {
            (Err(nf), _) => return Ok(Trust::not_found(&nf.reason)),
            (Ok(r), Some(crop)) => (r, crop),
            (Ok(_), None) => return Ok(Trust::not_found("the pose has no crop")),
        };
        let at;
        let r = match pose {
            Some(p) => {
                at = PnpResult {
                    pose: *p,
                    ..r.clone()
                };
                &at
            }
            None => r,
        };
        let prior = self.prior();
        let signals = trust::measure(&SignalInputs {
            result: r,
            refinement: est.refinement.as_ref(),
            located: est.located.as_ref(),
            vertices: &patient.vertices,
            scene: patient.scene.as_ref(),
            network_output: &est.network_output,
            crop,
            allowed,
            camera: k,
            prior: prior.as_ref(),
            threshold: self.options.mask_threshold,
            // The plane the network was run with (`run_crop`): under the options of the
            // estimate, which `trust_at`'s caller may have swapped back since.
            amodal: self.coordmap.meta.amodal
                && est.network_output.len() == 4 * crop.size * crop.size,
            visible_pixels: est.mask_pixels,
        })?;
        Ok(Trust::decide(
            signals,
            self.coordmap.meta.trust.as_ref(),
            self.options.working_range_mm,
        ))
    }
}

/// Errors unless the frame is usable with the camera and the hint's mask: a valid camera of
/// the frame's size, at least 2 × 2 pixels, a mask of the frame's size, a box inside it.
fn check_frame(frame: &RgbImage, k: &Intrinsics, hint: &Hint<'_>) -> Result<(), InferError> {
    // The ranges of a camera file (Python's K included): a principal point of 1e200 px made
    // EPnP's SVD spin before its iterations were capped.
    k.validate_frame()
        .map_err(|e| InferError::InvalidInput(e.to_string()))?;
    let (fw, fh) = frame.dimensions();
    if fw < 2 || fh < 2 {
        return Err(InferError::InvalidInput(format!(
            "the frame is {fw}×{fh} pixels, too small"
        )));
    }
    if (fw, fh) != (k.width, k.height) {
        return Err(InferError::InvalidInput(format!(
            "the frame is {fw}×{fh} but the camera is for {}×{}",
            k.width, k.height
        )));
    }
    if let Hint::BBox(b) = hint {
        b.check_inside(fw, fh)?;
    }
    if let Some(m) = hint.mask()
        && (m.width, m.height) != (fw as usize, fh as usize)
    {
        return Err(InferError::InvalidInput(format!(
            "the mask is {}×{} but the frame is {fw}×{fh}",
            m.width, m.height
        )));
    }
    Ok(())
}

/// The colour of every pixel when they are all the same.
fn uniform_colour(frame: &RgbImage) -> Option<[u8; 3]> {
    let first = frame.pixels().next()?.0;
    frame.pixels().all(|p| p.0 == first).then_some(first)
}

/// Hooks into [`Estimator::estimate_probed`] for diagnostics that know the truth (`incusreg eval
/// --oracle`): they may replace what the network saw, and see the render-and-compare selection with
/// its inputs. `()` is the probe that does nothing.
pub trait FrameProbe {
    /// The coordinate-map network's output on the crop it was run on (`[C, S, S]`: visibility, μ,
    /// ν, and the amodal silhouette when the score uses it), before anything uses it.
    fn network_output(&mut self, _crop: &Crop, _output: &mut [f32]) -> Result<(), InferError> {
        Ok(())
    }

    /// The render-and-compare selection's result (with `refine` only).
    fn selected(
        &mut self,
        _inputs: &SelectInputs<'_>,
        _result: &SelectResult,
    ) -> Result<(), InferError> {
        Ok(())
    }
}

impl FrameProbe for () {}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
