//! The pose pipeline: frame → (locator | mask | bbox) → zoomed crop → UNet → per-pixel
//! (visibility, μ, ν) → 3D points on the patient's mesh → robust PnP → pose with quality figures.

use std::time::Instant;

use image::RgbImage;
use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, PnpError, PnpOptions, PnpResult, Pose, solve_pnp};
use nalgebra::{Point2, Point3};
use serde_json::json;

use crate::hypotheses::CorrespondenceView;
use crate::model::builtin;
use crate::prior::{Side, ViewingPrior};
use crate::recess::{RecessAnatomy, RecessCue, Structure};
use crate::refine::{RefineInputs, RefineResult, SelectOptions, select_and_refine};
use crate::score::MappedScene;
use crate::{
    AtlasMap, BBox, Crop, InferError, Mask, ModelKind, ModelSource, Network, SessionOptions,
    UvInverter, coordmap_id, downscale_area,
};

/// Settings of the [`Estimator`].
#[derive(Debug, Clone)]
pub struct EstimatorOptions {
    pub session: SessionOptions,
    /// A pixel is the incus when the network's visibility probability exceeds this.
    pub mask_threshold: f32,
    /// How far (μ, ν units) a prediction may lie outside the mapped region and still be snapped
    /// onto its boundary (see [`UvInverter`]).
    pub uv_tolerance: f64,
    /// The RANSAC inlier threshold is at least this many crop pixels (converted to frame pixels):
    /// the network's output is only as sharp as the crop's sampling, so a zoomed-out crop of a large
    /// incus must tolerate proportionally larger reprojection errors than `pnp.threshold_px`.
    pub threshold_crop_px: f64,
    /// The robust PnP (RANSAC + LM + mirror disambiguation) settings.
    pub pnp: PnpOptions,
    /// Render-and-compare selection among pose hypotheses and refinement of the winner
    /// (`crate::refine`); `None` keeps the PnP pose.
    pub refine: Option<SelectOptions>,
    /// The viewing prior used to rank hypotheses (only with `refine`). It must come from the
    /// training cases only: a prior that saw the evaluated case leaks its pose.
    pub prior: PriorSource,
    /// Test-time augmentation: run the coordinate-map network on the 8 rotations and flips of the
    /// crop and average its outputs, each mapped back onto the crop's pixels (8 network runs in
    /// one batch).
    pub tta: bool,
    /// With the locator: how many of its blobs may be tried, most confident first (the highest
    /// mean probability, [`Mask::components_by_confidence`]), until the coordinate-map network
    /// sees an incus in the crop (1: the most confident blob only).
    pub locate_candidates: usize,
    /// With a mask hint: take the mask as the visible incus (the network's visibility is replaced
    /// by it, inside the crop) instead of intersecting it with the network's. For masks that
    /// outline exactly the visible mapped incus (a hand-drawn mask, another segmenter's output).
    pub mask_is_silhouette: bool,
}

/// Where the pipeline's viewing prior comes from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PriorSource {
    /// The coordinate-map model's metadata (the prior of the cases it was trained on); none when
    /// the model has none.
    #[default]
    Model,
    Given(ViewingPrior),
    Off,
}

impl Default for EstimatorOptions {
    fn default() -> Self {
        EstimatorOptions {
            session: SessionOptions::default(),
            mask_threshold: 0.5,
            uv_tolerance: 0.01,
            threshold_crop_px: 2.0,
            pnp: PnpOptions::default(),
            refine: None,
            prior: PriorSource::Model,
            tta: false,
            locate_candidates: 3,
            mask_is_silhouette: false,
        }
    }
}

/// How the incus is found in the frame before the zoomed crop.
#[derive(Debug, Clone, Copy)]
pub enum Hint<'a> {
    /// Run the locator network on the downscaled frame.
    Locate,
    /// A full-resolution mask (e.g. drawn by hand): only pixels inside it are used, and its
    /// largest component gives the bbox.
    Mask(&'a Mask),
    /// A mask with its bbox already known (one mask over a sequence: computed once).
    MaskWithBBox(&'a Mask, BBox),
    /// A bbox in frame pixels.
    BBox(BBox),
}

/// A patient's mesh prepared for the (μ, ν) → 3D inversion.
#[derive(Debug, Clone)]
pub struct Patient {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub inverter: UvInverter,
    /// The mapped mesh for render-and-compare (built when refinement is on).
    pub scene: Option<MappedScene>,
    /// The patient's facial nerve and chorda, for the facial-recess cue of the refinement.
    pub recess: Option<RecessAnatomy>,
}

impl Patient {
    /// Add the facial nerve and chorda tympani (same CT frame) for the facial-recess cue
    /// (`crate::recess`), used with refinement.
    pub fn with_recess(mut self, nerve: &Mesh, chorda: &Mesh) -> Patient {
        let s = |m: &Mesh| Structure {
            vertices: m.vertices.clone(),
            triangles: m.triangles.clone(),
        };
        self.recess = Some(RecessAnatomy {
            nerve: s(nerve),
            chorda: s(chorda),
        });
        self
    }
}

/// Per-stage wall-clock times of one frame, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Finding the incus: downscale + locator network + its blobs, or the mask's bbox
    /// (≈ 0 with a bbox given).
    pub locate: f64,
    /// Crop sampling + coordinate-map network.
    pub unet: f64,
    /// Per-pixel thresholding and (μ, ν) → 3D inversion.
    pub correspond: f64,
    pub pnp: f64,
    /// Hypotheses, render-and-compare scoring and refinement (0 when off).
    pub refine: f64,
    /// Everything above (no decoding or file I/O).
    pub total: f64,
}

/// 2D–3D correspondences of one frame, with the crop pixel each came from.
#[derive(Debug, Clone, Default)]
pub struct Correspondences {
    /// Continuous full-frame pixel coordinates.
    pub image: Vec<Point2<f64>>,
    /// Points on the patient's mesh (mm, CT frame).
    pub object: Vec<Point3<f64>>,
    /// Crop pixel index `j * S + i`.
    pub pixel: Vec<u32>,
}

/// What one frame gave.
#[derive(Debug, Clone)]
pub struct FrameEstimate {
    /// The bbox the crop was built from (`None` when the locator found nothing).
    pub bbox: Option<BBox>,
    pub crop: Option<Crop>,
    /// The network's output on the crop, `[C, S, S]` (visibility, μ, ν, and the amodal silhouette
    /// when the model has one and the score uses it), for scoring poses.
    pub network_output: Vec<f32>,
    /// Crop pixels above the visibility threshold (and inside a given mask).
    pub mask_pixels: usize,
    /// Tight frame bbox of those pixels (their squares in the crop): where the incus is seen, and
    /// the hint for the next frame of a video (`incusreg pose` tracks it instead of re-running the
    /// locator on every frame).
    pub visible_bbox: Option<BBox>,
    pub correspondences: Correspondences,
    /// The pose, or why there is none. With refinement on, `pose` is the selected and refined
    /// pose and `rmse_px` its reprojection error over the PnP inliers.
    pub outcome: Result<PnpResult, NotFound>,
    /// Which hypothesis won the render-and-compare selection, when refinement is on.
    pub refinement: Option<Refinement>,
    /// What the locator saw, when it placed the crop.
    pub located: Option<Located>,
    pub timings: Timings,
}

/// The locator's blobs on a frame and which one the crop was built from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Located {
    /// Blobs above the threshold (8-connected components).
    pub blobs: usize,
    /// The rank of the blob the crop was built from, most confident first (0 unless the
    /// coordinate-map network saw no incus in the crops of the blobs before it).
    pub chosen: usize,
    /// The chosen blob's mean probability.
    pub mean_probability: f32,
    /// The mean probability of the blob ranked next (of the first, when a later one was chosen):
    /// how clearly the locator preferred its choice. It can be the higher one when the next blob
    /// is a speck too small to rank on its mean ([`Mask::components_by_confidence`]).
    pub runner_up_mean_probability: Option<f32>,
}

impl Located {
    /// Below this mean probability the chosen blob is flagged as unsure. Over 987 held-out frames
    /// (11 fold locators, the three cases' real frames and re-views) the flag caught 143 of the
    /// 302 crops that held less than half the incus, and 42 of the 685 that held more
    /// (docs/results.md, "Which of the locator's blobs").
    pub const UNSURE_BELOW: f32 = 0.75;

    pub fn unsure(&self) -> bool {
        self.mean_probability < Self::UNSURE_BELOW
    }

    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "blobs": self.blobs,
            "chosen": self.chosen,
            "mean_probability": self.mean_probability,
            "runner_up_mean_probability": self.runner_up_mean_probability,
            "unsure": self.unsure(),
        })
    }
}

/// The outcome of the render-and-compare selection of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Refinement {
    /// The robust PnP pose before selection.
    pub pnp_pose: Pose,
    /// The winning hypothesis ("candidate 0" is the PnP pose).
    pub source: String,
    pub score: f64,
    pub runner_up_score: Option<f64>,
    /// Runner-up cost − winner cost (∞ without a distinct runner-up).
    pub margin: f64,
    /// The margin is small: the pose is ambiguous.
    pub ambiguous: bool,
    /// The direction of view is far (> 2 σ_d by default) from the viewing prior's mean.
    pub unusual_view: bool,
    /// Either of the two: look before trusting the pose.
    pub flagged: bool,
    pub hypotheses: usize,
    /// Angle (degrees) of the winner's rotation to the viewing prior's mean, when a prior is used.
    pub prior_deg: Option<f64>,
    /// The winner's facial-recess cost, when the cue is used and defined (lower: darker gap).
    pub recess: Option<f64>,
    /// With a measured depth: the winner's distance from it, `ln(z/z₀)/σ`.
    pub depth_sigmas: Option<f64>,
}

impl Refinement {
    /// Why the pose is flagged: "ambiguous" (small margin), "unusual view" (far from the prior).
    pub fn flags(&self) -> Vec<&'static str> {
        [
            self.ambiguous.then_some("ambiguous"),
            self.unusual_view.then_some("unusual view"),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    /// The `hypothesis` entry of the pose JSON (non-finite numbers as null).
    pub fn to_json(&self) -> serde_json::Value {
        let num = |x: f64| {
            if x.is_finite() {
                json!(x)
            } else {
                serde_json::Value::Null
            }
        };
        json!({
            "winner": self.source,
            "score": num(self.score),
            "runner_up_score": self.runner_up_score.map(num),
            "margin": num(self.margin),
            "flagged": self.flagged,
            "flags": self.flags(),
            "hypotheses": self.hypotheses,
            "prior_deg": self.prior_deg.map(num),
            "recess": self.recess.map(num),
            "depth_sigmas": self.depth_sigmas.map(num),
        })
    }
}

/// Why a frame has no pose.
#[derive(Debug, Clone, PartialEq)]
pub struct NotFound {
    pub reason: String,
}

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
    name: &str,
    bytes: Option<&'static [u8]>,
    flag: &str,
) -> Result<ModelSource, InferError> {
    bytes
        .map(|bytes| ModelSource::Bytes {
            name: format!("built-in {name}"),
            bytes,
        })
        .ok_or_else(|| {
            InferError::model(
                &format!("built-in {name}"),
                format!("no built-in {name} in this build; pass {flag}"),
            )
        })
}

impl Estimator {
    /// The built-in coordinate-map model (models/coordmap.onnx at build time), or an error
    /// saying to pass `--model`.
    pub fn builtin_coordmap() -> Result<ModelSource, InferError> {
        builtin_or("coordmap model", builtin::COORDMAP_ONNX, "--model")
    }

    pub fn builtin_locator() -> Result<ModelSource, InferError> {
        builtin_or("locator model", builtin::LOCATOR_ONNX, "--locator")
    }

    /// The built-in atlas map (models/atlas_map.json at build time).
    pub fn builtin_map() -> Result<(AtlasMap, String), InferError> {
        let origin = "built-in atlas map".to_string();
        let bytes = builtin::ATLAS_MAP_JSON.ok_or_else(|| {
            InferError::map(&origin, "no built-in atlas map in this build; pass --map")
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

    /// The zoomed crop around `bbox` and the coordinate-map network's output on it (averaged over
    /// the dihedral transforms with TTA).
    fn run_crop(&mut self, frame: &RgbImage, bbox: &BBox) -> Result<(Crop, Vec<f32>), InferError> {
        let meta = &self.coordmap.meta;
        let s = meta.input_width;
        let crop = Crop::from_bbox(
            bbox,
            meta.crop_scale.expect("coordmap metadata has crop_scale"),
            s,
        );
        let mut input = vec![0f32; 3 * s * s];
        crop.sample(frame, meta.mean, meta.std, &mut input);
        // The amodal plane only serves the render-and-compare score: without it the model's
        // switch skips the decoders that make it.
        let amodal = meta.amodal && self.uses_amodal();
        let channels = if amodal { 4 } else { 3 };
        let out = if self.options.tta {
            let batch = dihedral_batch(&input, s);
            dihedral_mean(&self.coordmap.run_planes(&batch, 8, amodal)?, s, channels)
        } else {
            self.coordmap.run_planes(&input, 1, amodal)?
        };
        Ok((crop, out))
    }

    /// Whether this frame's score compares renders with the amodal silhouette (refinement on, the
    /// amodal term allowed, no measured depth).
    fn uses_amodal(&self) -> bool {
        self.options
            .refine
            .as_ref()
            .is_some_and(|r| r.score.uses_amodal())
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

    /// Check a patient's mesh against the map and the model (same vertex count as the atlas, same
    /// coordinate-map identity) and index it for the inversion.
    pub fn prepare(&self, mesh: &Mesh, origin: &str) -> Result<Patient, InferError> {
        let n = self.map.num_vertices();
        if mesh.vertices.len() != n {
            return Err(InferError::InvalidInput(format!(
                "{origin}: the mesh has {} vertices, but the atlas map ({}) has {n}: it is not in atlas correspondence (fit the atlas to it first: incusreg fit-atlas {origin} -o fitted.obj)",
                mesh.vertices.len(),
                self.map_origin
            )));
        }
        let id = coordmap_id(
            &mesh.triangles,
            self.map.north,
            self.map.south,
            &self.map.region(),
        );
        let model_id = self.coordmap.meta.coordmap_id.as_deref().unwrap_or("");
        if id != model_id {
            return Err(InferError::InvalidInput(format!(
                "{origin}: coordinate-map id {id} (mesh triangles + {}) does not match the model's {model_id} ({}); a mesh not in the atlas's vertex order needs incusreg fit-atlas {origin} -o fitted.obj first",
                self.map_origin,
                self.coordmap.origin()
            )));
        }
        let inverter = UvInverter::new(&self.map, &mesh.triangles, self.options.uv_tolerance)
            .map_err(|e| InferError::InvalidInput(format!("{origin}: {e}")))?;
        let scene = match self.options.refine {
            Some(_) => Some(
                MappedScene::new(&mesh.vertices, &mesh.triangles, &self.map)
                    .map_err(|e| InferError::InvalidInput(format!("{origin}: {e}")))?
                    .with_side(Side::of_atlas_mesh(&mesh.vertices, &mesh.triangles)),
            ),
            None => None,
        };
        Ok(Patient {
            vertices: mesh.vertices.clone(),
            triangles: mesh.triangles.clone(),
            inverter,
            scene,
            recess: None,
        })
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
        k.validate()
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
        if let Hint::Mask(m) | Hint::MaskWithBBox(m, _) = hint
            && (m.width, m.height) != (fw as usize, fh as usize)
        {
            return Err(InferError::InvalidInput(format!(
                "the mask is {}×{} but the frame is {fw}×{fh}",
                m.width, m.height
            )));
        }
        let start = Instant::now();
        let mut est = FrameEstimate {
            bbox: None,
            crop: None,
            network_output: Vec::new(),
            mask_pixels: 0,
            visible_bbox: None,
            correspondences: Correspondences::default(),
            outcome: Err(NotFound {
                reason: String::new(),
            }),
            refinement: None,
            located: None,
            timings: Timings::default(),
        };
        let not_found = |mut est: FrameEstimate, reason: String, start: Instant| {
            est.outcome = Err(NotFound { reason });
            est.timings.total = ms(start);
            Ok(est)
        };

        // 1. Where is the incus?
        let t = Instant::now();
        // The locator's candidate boxes, and every blob's mean probability, most confident first.
        let mut located: Vec<BBox> = Vec::new();
        let mut blob_means: Vec<f32> = Vec::new();
        let bbox = match hint {
            Hint::BBox(b) => Some(b),
            Hint::Mask(m) => m.bbox_in_frame(fw, fh).map(|(b, _)| b),
            Hint::MaskWithBBox(_, b) => Some(b),
            Hint::Locate => {
                self.load_locator()?;
                let loc = self.locator.as_mut().expect("loaded above");
                let (w, h) = (loc.meta.input_width, loc.meta.input_height);
                let input = downscale_area(frame, w, h, loc.meta.mean, loc.meta.std);
                let p = loc.run(&input, 1)?;
                let mask = Mask::from_probabilities(w, h, &p, self.options.mask_threshold);
                let ranked = mask.components_by_confidence(&p);
                located = ranked
                    .iter()
                    .take(self.options.locate_candidates.max(1))
                    .map(|(c, _)| mask.component_bbox(c, fw, fh))
                    .collect();
                blob_means = ranked.iter().map(|&(_, mean)| mean).collect();
                located.first().copied()
            }
        };
        est.timings.locate = if matches!(hint, Hint::Locate) {
            ms(t)
        } else {
            0.0
        };
        let Some(bbox) = bbox.filter(|b| b.overlaps(fw, fh)) else {
            let reason = match hint {
                Hint::Locate => "the locator found no incus in the frame",
                Hint::Mask(_) | Hint::MaskWithBBox(..) => "the mask is empty",
                Hint::BBox(_) => "the bbox lies outside the frame",
            };
            return not_found(est, reason.into(), start);
        };

        // 2. Zoomed crop of the full-resolution frame → UNet. The locator's most confident blob is
        // not always the incus (on unseen patients a bright bone edge can win): when the
        // coordinate-map network sees no incus in its crop, the next blobs are tried in turn.
        let t = Instant::now();
        let s = self.coordmap.meta.input_width;
        let thr = self.options.mask_threshold;
        if located.is_empty() {
            located.push(bbox);
        }
        // The first candidate where the network sees an incus, else the first (the most confident).
        let mut kept: Option<(usize, BBox, Crop, Vec<f32>)> = None;
        for (rank, &b) in located.iter().enumerate() {
            let (crop, out) = self.run_crop(frame, &b)?;
            let sees = network_sees_incus(&out, s, thr);
            if sees || kept.is_none() {
                kept = Some((rank, b, crop, out));
            }
            if sees {
                break;
            }
        }
        let (rank, bbox, crop, mut out) = kept.expect("at least one candidate");
        // The runner-up is the blob ranked next, tried or not, or the first when a later one won.
        est.located = blob_means.get(rank).map(|&mean| Located {
            blobs: blob_means.len(),
            chosen: rank,
            mean_probability: mean,
            runner_up_mean_probability: blob_means.get(if rank == 0 { 1 } else { 0 }).copied(),
        });
        probe.network_output(&crop, &mut out)?;
        est.bbox = Some(bbox);
        est.crop = Some(crop);
        est.timings.unet = ms(t);

        // 3. Per pixel: visible → (μ, ν) → 3D point; the pixel's centre → frame coordinates.
        let t = Instant::now();
        let plane = s * s;
        let user_mask = match hint {
            Hint::Mask(m) | Hint::MaskWithBBox(m, _) => Some(m),
            _ => None,
        };
        // The crop pixels inside the user's mask, once: they restrict the correspondences and the
        // refinement, or (as the silhouette) replace the network's visibility.
        let allowed: Option<Vec<bool>> = user_mask.map(|m| {
            (0..plane)
                .map(|p| {
                    let (x, y) = crop.pixel_to_frame((p % s) as f64, (p / s) as f64);
                    m.contains(x, y)
                })
                .collect()
        });
        if let (true, Some(a)) = (self.options.mask_is_silhouette, &allowed) {
            for (v, &inside) in out[..plane].iter_mut().zip(a) {
                *v = if inside { 1.0 } else { 0.0 };
            }
        }
        let c = &mut est.correspondences;
        let (mut i_lo, mut i_hi, mut j_lo, mut j_hi) = (usize::MAX, 0, usize::MAX, 0);
        for j in 0..s {
            for i in 0..s {
                let p = j * s + i;
                if out[p] <= thr {
                    continue;
                }
                if allowed.as_ref().is_some_and(|a| !a[p]) {
                    continue;
                }
                let (x, y) = crop.pixel_to_frame(i as f64, j as f64);
                est.mask_pixels += 1;
                (i_lo, i_hi, j_lo, j_hi) = (i_lo.min(i), i_hi.max(i), j_lo.min(j), j_hi.max(j));
                let Some(hit) = patient
                    .inverter
                    .locate(out[plane + p] as f64, out[2 * plane + p] as f64)
                else {
                    continue;
                };
                let q = hit.point(&patient.vertices);
                c.image.push(Point2::new(x, y));
                c.object.push(Point3::new(q[0], q[1], q[2]));
                c.pixel.push(p as u32);
            }
        }
        if est.mask_pixels > 0 {
            let step = crop.side / s as f64;
            est.visible_bbox = Some(BBox {
                x: crop.x0 + i_lo as f64 * step,
                y: crop.y0 + j_lo as f64 * step,
                w: (i_hi + 1 - i_lo) as f64 * step,
                h: (j_hi + 1 - j_lo) as f64 * step,
            });
        }
        est.network_output = out;
        est.timings.correspond = ms(t);
        if est.mask_pixels == 0 {
            return not_found(est, "the network sees no incus in the crop".into(), start);
        }
        let n = est.correspondences.image.len();
        if n < 4 {
            let reason = format!(
                "only {n} usable correspondences ({} visible pixels; need at least 4)",
                est.mask_pixels
            );
            return not_found(est, reason, start);
        }

        // 4. Robust PnP.
        let t = Instant::now();
        let result = solve_pnp(
            &est.correspondences.object,
            &est.correspondences.image,
            k,
            &PnpOptions {
                threshold_px: self
                    .options
                    .pnp
                    .threshold_px
                    .max(self.options.threshold_crop_px * crop.side / s as f64),
                ..self.options.pnp
            },
        );
        est.timings.pnp = ms(t);
        est.timings.total = ms(start);
        est.outcome = match result {
            Ok(r)
                if r.pose
                    .rotation
                    .matrix()
                    .iter()
                    .chain(r.pose.translation.iter())
                    .all(|x| x.is_finite()) =>
            {
                Ok(r)
            }
            Ok(_) => Err(NotFound {
                reason: "PnP returned a non-finite pose".into(),
            }),
            Err(e @ PnpError::InvalidCamera(_)) => {
                return Err(InferError::InvalidInput(e.to_string()));
            }
            Err(e) => Err(NotFound {
                reason: format!("PnP failed: {e}"),
            }),
        };
        if let (Some(select), Some(scene), Ok(r)) =
            (&self.options.refine, &patient.scene, &mut est.outcome)
        {
            let t = Instant::now();
            let c = &est.correspondences;
            let prior = self.prior();
            let cue = match &patient.recess {
                Some(a) => Some(RecessCue::new(frame, a)?),
                None => None,
            };
            let inputs = RefineInputs {
                scene,
                crop: &crop,
                network_output: &est.network_output,
                allowed: allowed.as_deref(),
                camera: k,
                correspondences: Some(CorrespondenceView {
                    image: &c.image,
                    object: &c.object,
                    pixel: &c.pixel,
                }),
                candidates: std::slice::from_ref(&r.pose),
                prior: prior.as_ref(),
                recess: cue.as_ref(),
                options: select,
            };
            if let Some(res) = select_and_refine(&inputs)? {
                probe.selected(&inputs, &res)?;
                est.refinement = Some(Refinement {
                    pnp_pose: r.pose,
                    source: res.source.name(),
                    score: res.cost,
                    runner_up_score: res.runner_up_score,
                    margin: res.margin,
                    ambiguous: res.ambiguous,
                    unusual_view: res.unusual_view,
                    flagged: res.flagged,
                    hypotheses: res.hypotheses.len(),
                    prior_deg: res.score.prior_deg,
                    recess: res.recess,
                    depth_sigmas: res.score.depth_sigmas,
                });
                r.pose = res.pose;
                r.rmse_px = inlier_rmse(&res.pose, c, &r.inliers, k);
            }
            est.timings.refine = ms(t);
            est.timings.total = ms(start);
        }
        Ok(est)
    }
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
        _inputs: &RefineInputs<'_>,
        _result: &RefineResult,
    ) -> Result<(), InferError> {
        Ok(())
    }
}

impl FrameProbe for () {}

/// Whether the coordinate-map network sees an incus in a crop: at least 1 % of its pixels
/// visible (the visible part of a training crop is at least 4 %, and on an unseen patient the
/// network under-segments).
fn network_sees_incus(out: &[f32], s: usize, threshold: f32) -> bool {
    let visible = out[..s * s].iter().filter(|&&p| p > threshold).count();
    100 * visible >= s * s
}

/// `cam_R_m2c` (9, row-major), `cam_t_m2c` (3, mm) and `cam_T_obj` (4×4 rows) of a pose.
pub fn pose_json(pose: &Pose) -> [(&'static str, serde_json::Value); 3] {
    let r = pose.rotation.matrix();
    let t = pose.translation;
    let m = pose.to_homogeneous();
    [
        (
            "cam_R_m2c",
            json!((0..9).map(|i| r[(i / 3, i % 3)]).collect::<Vec<_>>()),
        ),
        ("cam_t_m2c", json!([t.x, t.y, t.z])),
        (
            "cam_T_obj",
            json!(
                (0..4)
                    .map(|i| (0..4).map(|j| m[(i, j)]).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            ),
        ),
    ]
}

impl FrameEstimate {
    /// The frame's entry of the `incusreg pose` JSON (without the frame's name and decoding
    /// time, which the caller knows): the pose with its quality figures, or `found: false` and
    /// the reason, and the per-stage timings (ms).
    pub fn to_json(&self) -> serde_json::Value {
        let t = &self.timings;
        let mut e = json!({
            "found": self.outcome.is_ok(),
            "bbox": self.bbox.map(|b| vec![b.x, b.y, b.w, b.h]),
            "visible_pixels": self.mask_pixels,
            "locator": self.located.map(|l| l.to_json()),
            "correspondences": self.correspondences.image.len(),
            "timings_ms": {
                "locate": t.locate,
                "unet": t.unet,
                "correspond": t.correspond,
                "pnp": t.pnp,
                "total": t.total,
            },
        });
        match &self.outcome {
            Err(nf) => e["reason"] = json!(nf.reason),
            Ok(r) => {
                for (k, v) in pose_json(&r.pose) {
                    e[k] = v;
                }
                e["inliers"] = json!(r.inlier_count);
                e["reprojection_rmse_px"] = json!(r.rmse_px);
                e["std_rot_deg"] = json!(r.std_rot_deg);
                e["std_t_mm"] = json!(r.std_t_mm);
                e["std_centroid_mm"] = json!(r.std_centroid_mm);
                e["mirror_chosen"] = json!(r.mirror_chosen);
            }
        }
        if self.refinement.is_some() || t.refine > 0.0 {
            e["timings_ms"]["refine"] = json!(t.refine);
        }
        if let Some(f) = &self.refinement {
            e["hypothesis"] = f.to_json();
        }
        e
    }
}

/// The pixel of an `s × s` image that pixel `(i, j)` of its `k`-th dihedral transform (`k < 8`:
/// `k / 4` flips left–right, then `k % 4` quarter turns) shows.
fn dihedral_source(k: usize, i: usize, j: usize, s: usize) -> (usize, usize) {
    let (mut a, mut b) = (i, j);
    if k >= 4 {
        a = s - 1 - a;
    }
    for _ in 0..k % 4 {
        (a, b) = (b, s - 1 - a);
    }
    (a, b)
}

/// The 8 dihedral transforms of a `[C, s, s]` image, as a `[8, C, s, s]` batch.
fn dihedral_batch(image: &[f32], s: usize) -> Vec<f32> {
    let plane = s * s;
    let channels = image.len() / plane;
    let mut out = vec![0f32; 8 * image.len()];
    for k in 0..8 {
        for j in 0..s {
            for i in 0..s {
                let (a, b) = dihedral_source(k, i, j, s);
                for c in 0..channels {
                    out[(k * channels + c) * plane + j * s + i] = image[c * plane + b * s + a];
                }
            }
        }
    }
    out
}

/// The mean of a `[8, C, s, s]` batch of outputs of [`dihedral_batch`]'s images, each pixel
/// returned to where it came from: `[C, s, s]`.
fn dihedral_mean(outputs: &[f32], s: usize, channels: usize) -> Vec<f32> {
    let plane = s * s;
    let mut sum = vec![0f32; channels * plane];
    for k in 0..8 {
        for j in 0..s {
            for i in 0..s {
                let (a, b) = dihedral_source(k, i, j, s);
                for c in 0..channels {
                    sum[c * plane + b * s + a] += outputs[(k * channels + c) * plane + j * s + i];
                }
            }
        }
    }
    sum.iter_mut().for_each(|x| *x /= 8.0);
    sum
}

/// RMS reprojection error (px) of `pose` over the inlier correspondences.
fn inlier_rmse(pose: &Pose, c: &Correspondences, inliers: &[bool], k: &Intrinsics) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for ((img, obj), &inlier) in c.image.iter().zip(&c.object).zip(inliers) {
        if let (true, Some(p)) = (inlier, k.project(&pose.transform(obj).coords)) {
            sum += (p - img).norm_squared();
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::invert::tests::uv_sphere;
    use crate::onnx_fixture::{identity_coordmap, max_locator};
    use incusreg_pnp::Pose;
    use nalgebra::{Rotation3, Vector3};
    use std::io::Write;

    const RADIUS: f64 = 1.5;

    #[test]
    fn the_dihedral_transforms_are_eight_distinct_bijections_undone_by_the_mean() {
        let s = 5;
        let mut seen = std::collections::HashSet::new();
        for k in 0..8 {
            let map: Vec<(usize, usize)> = (0..s * s)
                .map(|p| dihedral_source(k, p % s, p / s, s))
                .collect();
            let mut sorted = map.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), s * s, "transform {k} is not a bijection");
            assert!(seen.insert(map), "transform {k} repeats another");
        }
        // A network that is the identity on each image: the mean of its mapped-back outputs is
        // the input itself.
        let image: Vec<f32> = (0..3 * s * s).map(|x| (x * 7 % 11) as f32).collect();
        let batch = dihedral_batch(&image, s);
        assert_eq!(batch.len(), 8 * image.len());
        assert_eq!(
            &batch[..image.len()],
            &image[..],
            "transform 0 is the identity"
        );
        assert_eq!(dihedral_mean(&batch, s, 3), image);
    }

    /// A frame whose pixels encode what a perfect network would output — red = visible,
    /// green = μ, blue = ν (8 bits each) — of a sphere of radius `RADIUS` with the exact
    /// latitude/longitude map, ray-traced at `pose`.
    fn coded_frame(k: &Intrinsics, pose: &Pose) -> RgbImage {
        let c = pose.translation;
        RgbImage::from_fn(k.width, k.height, |col, row| {
            let d = Vector3::new(
                (col as f64 + 0.5 - k.cx) / k.fx,
                (row as f64 + 0.5 - k.cy) / k.fy,
                1.0,
            );
            let (a, b, cc) = (d.dot(&d), -2.0 * d.dot(&c), c.dot(&c) - RADIUS * RADIUS);
            let disc = b * b - 4.0 * a * cc;
            if disc < 0.0 {
                return image::Rgb([0, 0, 0]);
            }
            let s = (-b - disc.sqrt()) / (2.0 * a);
            let x = pose.rotation.inverse() * (d * s - c);
            let mu = (x.z / RADIUS).clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
            let nu = (x.y.atan2(x.x) / (2.0 * std::f64::consts::PI)).rem_euclid(1.0);
            image::Rgb([255, (mu * 255.0).round() as u8, (nu * 255.0).round() as u8])
        })
    }

    fn temp_model(bytes: &[u8]) -> tempfile::NamedTempFile {
        let mut f = tempfile::Builder::new().suffix(".onnx").tempfile().unwrap();
        f.write_all(bytes).unwrap();
        f
    }

    struct Fixture {
        estimator: Estimator,
        patient: Patient,
        k: Intrinsics,
        _files: Vec<tempfile::NamedTempFile>,
    }

    fn fixture() -> Option<Fixture> {
        if !crate::library_available() {
            eprintln!(
                "skipping: no ONNX Runtime library found (set ORT_DYLIB_PATH or run `make setup`)"
            );
            return None;
        }
        let (v, f, map) = uv_sphere(24, 48);
        let v: Vec<[f64; 3]> = v.iter().map(|p| p.map(|x| x * RADIUS)).collect();
        let mesh = Mesh::new(v, f).unwrap();
        let id = coordmap_id(&mesh.triangles, map.north, map.south, &map.region());
        let coord = temp_model(&identity_coordmap(64, 1.3, &id));
        let loc = temp_model(&max_locator(64, 48));
        let mut estimator = Estimator::new(
            &ModelSource::File(coord.path().to_path_buf()),
            Some(ModelSource::File(loc.path().to_path_buf())),
            (map, "sphere map".into()),
            EstimatorOptions::default(),
        )
        .unwrap();
        estimator.load_locator().unwrap();
        let patient = estimator.prepare(&mesh, "sphere.obj").unwrap();
        let k = Intrinsics::new(50_000.0, 50_000.0, 320.0, 240.0, 640, 480).unwrap();
        Some(Fixture {
            estimator,
            patient,
            k,
            _files: vec![coord, loc],
        })
    }

    fn truth() -> Pose {
        Pose::new(
            Rotation3::from_euler_angles(0.6, -0.3, 0.4),
            Vector3::new(0.3, -0.2, 400.0),
        )
    }

    fn check_pose(est: &FrameEstimate, gt: &Pose) {
        let r = est
            .outcome
            .as_ref()
            .unwrap_or_else(|e| panic!("not found: {}", e.reason));
        let rot = (r.pose.rotation.inverse() * gt.rotation)
            .angle()
            .to_degrees();
        // The sphere's centre is the object origin: t is its camera-frame position.
        let dt = r.pose.translation - gt.translation;
        eprintln!(
            "rotation error {rot:.4}°, t error {:.4} {:.4} {:.4} mm, inliers {}/{}",
            dt.x,
            dt.y,
            dt.z,
            r.inlier_count,
            est.correspondences.image.len()
        );
        assert!(rot < 0.5, "rotation error {rot}°");
        assert!(
            dt.x.abs() < 0.01 && dt.y.abs() < 0.01,
            "lateral error {dt:?}"
        );
        // Depth at f = 50,000 px and 400 mm is only seen through the image scale (≈ 0.1 % per 0.4 mm).
        assert!(dt.z.abs() < 2.0, "depth error {}", dt.z);
        assert!(r.inlier_count as f64 > 0.8 * est.correspondences.image.len() as f64);
    }

    #[test]
    fn full_chain_recovers_a_known_pose_through_the_locator() {
        let Some(mut fx) = fixture() else { return };
        let gt = truth();
        let frame = coded_frame(&fx.k, &gt);
        let est = fx
            .estimator
            .estimate(&frame, &fx.patient, &fx.k, Hint::Locate)
            .unwrap();
        let b = est.bbox.unwrap();
        // The network's visible region (here the whole disc) gives the same box, up to a crop pixel.
        let v = est.visible_bbox.unwrap();
        let step = est.crop.unwrap().side / 64.0;
        assert!(
            (v.x - b.x).abs() < 1.5 * step && (v.w - b.w).abs() < 3.0 * step,
            "{v:?} vs {b:?}"
        );
        // The sphere projects to a disc of radius ≈ f r / z = 187.5 px around (357.5, 215).
        let (u, v) = (
            320.0 + 50_000.0 * 0.3 / 400.0,
            240.0 - 50_000.0 * 0.2 / 400.0,
        );
        assert!(
            (b.x + b.w / 2.0 - u).abs() < 10.0 && (b.y + b.h / 2.0 - v).abs() < 10.0,
            "{b:?}"
        );
        assert!((b.w - 375.0).abs() < 20.0, "{b:?}");
        check_pose(&est, &gt);
        assert!(est.timings.total >= est.timings.unet + est.timings.pnp);
        let j = est.to_json();
        assert_eq!(j["found"], true);
        assert_eq!(j["cam_R_m2c"].as_array().unwrap().len(), 9);
        assert_eq!(j["cam_T_obj"][3], json!([0.0, 0.0, 0.0, 1.0]));
        assert!(j["std_rot_deg"].as_f64().unwrap() > 0.0);
    }

    /// A wider frame than the fixture's with the coded sphere and, right of it, a 300 × 300 patch
    /// of one colour: (camera, true pose, frame). The sphere is a disc of radius ≈ 125 px around
    /// (556.7, 240); the patch is larger, and its crop (1.3 × 300 px around x = 1050) stays right
    /// of x = 855, so it does not reach the sphere.
    fn sphere_beside_a_patch(colour: [u8; 3]) -> (Intrinsics, Pose, RgbImage) {
        let k = Intrinsics::new(50_000.0, 50_000.0, 640.0, 240.0, 1280, 480).unwrap();
        let gt = Pose::new(
            Rotation3::from_euler_angles(0.6, -0.3, 0.4),
            Vector3::new(-1.0, 0.0, 600.0),
        );
        let mut frame = coded_frame(&k, &gt);
        for row in 90..390 {
            for col in 900..1200 {
                frame.put_pixel(col, row, image::Rgb(colour));
            }
        }
        (k, gt, frame)
    }

    /// The locator's first blob (larger, and as confident) is a bright patch the coordinate-map
    /// network sees nothing in (blue: no visibility channel); the next blob is the incus, and it
    /// is the one kept.
    #[test]
    fn a_larger_false_blob_of_the_locator_gives_way_to_the_incus() {
        let Some(mut fx) = fixture() else { return };
        let (k, gt, frame) = sphere_beside_a_patch([0, 0, 255]);
        let est = fx
            .estimator
            .estimate(&frame, &fx.patient, &k, Hint::Locate)
            .unwrap();
        let b = est.bbox.unwrap();
        assert!((b.x + b.w / 2.0 - 556.7).abs() < 15.0, "{b:?}");
        check_pose(&est, &gt);
        // The report names the second blob, and the patch (all 1) as the runner-up.
        let l = est.located.unwrap();
        assert_eq!((l.blobs, l.chosen), (2, 1));
        assert!(
            l.mean_probability < 1.0 && l.mean_probability > 0.5,
            "{l:?}"
        );
        assert_eq!(l.runner_up_mean_probability, Some(1.0));
        assert_eq!(est.to_json()["locator"]["chosen"], 1);
        assert_eq!(
            est.to_json()["locator"]["unsure"],
            l.mean_probability < 0.75
        );
        // With the first blob only: the patch, where nothing is seen.
        fx.estimator.options.locate_candidates = 1;
        let est = fx
            .estimator
            .estimate(&frame, &fx.patient, &k, Hint::Locate)
            .unwrap();
        let b = est.bbox.unwrap();
        assert!((b.x + b.w / 2.0 - 1050.0).abs() < 25.0, "{b:?}");
        assert!(est.outcome.unwrap_err().reason.contains("sees no incus"));
    }

    /// A larger blob the locator is lukewarm about (grey: 0.59 in every channel) ranks below the
    /// incus it is sure of, so the incus is the first candidate, even with one candidate only.
    #[test]
    fn the_locator_s_most_confident_blob_comes_first_not_its_largest() {
        let Some(mut fx) = fixture() else { return };
        let (k, gt, frame) = sphere_beside_a_patch([150, 150, 150]);
        fx.estimator.options.locate_candidates = 1;
        let est = fx
            .estimator
            .estimate(&frame, &fx.patient, &k, Hint::Locate)
            .unwrap();
        let b = est.bbox.unwrap();
        assert!((b.x + b.w / 2.0 - 556.7).abs() < 15.0, "{b:?}");
        check_pose(&est, &gt);
        let l = est.located.unwrap();
        assert_eq!((l.blobs, l.chosen), (2, 0));
        let runner_up = l.runner_up_mean_probability.unwrap();
        assert!((runner_up - 150.0 / 255.0).abs() < 1e-3, "{l:?}");
        assert!(l.mean_probability > runner_up);
        // The lukewarm patch alone would be flagged; the incus is not.
        assert!(!l.unsure());
        let patch = Located {
            mean_probability: runner_up,
            ..l
        };
        assert!(patch.unsure());
    }

    #[test]
    fn full_chain_with_a_bbox_and_with_a_mask() {
        let Some(mut fx) = fixture() else { return };
        let gt = truth();
        let frame = coded_frame(&fx.k, &gt);
        let bbox = BBox::new(170.0, 27.5, 375.0, 375.0).unwrap();
        let est = fx
            .estimator
            .estimate(&frame, &fx.patient, &fx.k, Hint::BBox(bbox))
            .unwrap();
        assert!(est.timings.locate < 1.0);
        check_pose(&est, &gt);
        assert!(est.located.is_none() && est.to_json()["locator"].is_null());
        let mask = Mask {
            width: 640,
            height: 480,
            data: frame.pixels().map(|p| p[0] > 0).collect(),
        };
        let est = fx
            .estimator
            .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
            .unwrap();
        check_pose(&est, &gt);
    }

    /// The network misses the right half of the incus (no visibility there); a mask of all of it
    /// only restricts the network's pixels, unless it is declared the silhouette.
    #[test]
    fn a_mask_declared_the_silhouette_replaces_the_networks_visibility() {
        let Some(mut fx) = fixture() else { return };
        let gt = truth();
        let mut frame = coded_frame(&fx.k, &gt);
        let mask = Mask {
            width: 640,
            height: 480,
            data: frame.pixels().map(|p| p[0] > 0).collect(),
        };
        for (col, _, p) in frame.enumerate_pixels_mut() {
            if col > 357 {
                p[0] = 0;
            }
        }
        let restricted = fx
            .estimator
            .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
            .unwrap();
        fx.estimator.options.mask_is_silhouette = true;
        let silhouette = fx
            .estimator
            .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
            .unwrap();
        let (a, b) = (restricted.mask_pixels, silhouette.mask_pixels);
        assert!(
            (a as f64) < 0.6 * b as f64 && (a as f64) > 0.4 * b as f64,
            "{a} vs {b}"
        );
        let plane = 64 * 64;
        let crop = silhouette.crop.unwrap();
        for (p, &v) in silhouette.network_output[..plane].iter().enumerate() {
            let (x, y) = crop.pixel_to_frame((p % 64) as f64, (p / 64) as f64);
            assert_eq!(v, if mask.contains(x, y) { 1.0 } else { 0.0 });
        }
        check_pose(&silhouette, &gt);
    }

    #[test]
    fn no_incus_gives_not_found_with_a_reason() {
        let Some(mut fx) = fixture() else { return };
        let black = RgbImage::new(640, 480);
        let est = fx
            .estimator
            .estimate(&black, &fx.patient, &fx.k, Hint::Locate)
            .unwrap();
        assert!(
            est.outcome
                .unwrap_err()
                .reason
                .contains("locator found no incus")
        );
        let est = fx
            .estimator
            .estimate(
                &black,
                &fx.patient,
                &fx.k,
                Hint::BBox(BBox::new(10.0, 10.0, 50.0, 50.0).unwrap()),
            )
            .unwrap();
        assert!(est.outcome.unwrap_err().reason.contains("sees no incus"));
        let empty = Mask {
            width: 640,
            height: 480,
            data: vec![false; 640 * 480],
        };
        let est = fx
            .estimator
            .estimate(&black, &fx.patient, &fx.k, Hint::Mask(&empty))
            .unwrap();
        assert!(est.outcome.unwrap_err().reason.contains("mask is empty"));
    }

    #[test]
    fn bad_input_is_an_error() {
        let Some(mut fx) = fixture() else { return };
        let small = RgbImage::new(320, 240);
        let e = fx
            .estimator
            .estimate(&small, &fx.patient, &fx.k, Hint::Locate)
            .unwrap_err();
        assert!(
            e.is_input() && e.to_string().contains("camera is for 640×480"),
            "{e}"
        );
        let tiny = RgbImage::new(1, 1);
        assert!(
            fx.estimator
                .estimate(&tiny, &fx.patient, &fx.k, Hint::Locate)
                .unwrap_err()
                .is_input()
        );
        let mask = Mask {
            width: 10,
            height: 10,
            data: vec![true; 100],
        };
        let frame = RgbImage::new(640, 480);
        assert!(
            fx.estimator
                .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
                .unwrap_err()
                .is_input()
        );
        // A mesh with another vertex count, and one with other triangles (another coordmap id).
        let (v, f, _) = uv_sphere(12, 20);
        let e = fx
            .estimator
            .prepare(&Mesh::new(v, f).unwrap(), "other.obj")
            .unwrap_err();
        assert!(e.to_string().contains("not in atlas correspondence"), "{e}");
        assert!(
            e.to_string().contains("incusreg fit-atlas other.obj"),
            "{e}"
        );
        let mut t = fx.patient.triangles.clone();
        t.swap(0, 1);
        let e = fx
            .estimator
            .prepare(&Mesh::new(fx.patient.vertices.clone(), t).unwrap(), "x.obj")
            .unwrap_err();
        assert!(e.to_string().contains("does not match the model"), "{e}");
        assert!(e.to_string().contains("incusreg fit-atlas x.obj"), "{e}");
    }

    #[test]
    fn models_breaking_the_contract_are_refused() {
        if !crate::library_available() {
            eprintln!("skipping: no ONNX Runtime library found");
            return;
        }
        let opts = SessionOptions::default();
        let load = |bytes: &[u8], kind| {
            let f = temp_model(bytes);
            Network::load(&ModelSource::File(f.path().to_path_buf()), kind, &opts).map(|n| n.meta)
        };
        let ok = load(&identity_coordmap(32, 1.5, "00"), ModelKind::CoordMap).unwrap();
        assert_eq!(
            (ok.input_width, ok.crop_scale, ok.coordmap_id.as_deref()),
            (32, Some(1.5), Some("00"))
        );
        let e = load(&identity_coordmap(32, 1.5, "00"), ModelKind::Locator).unwrap_err();
        assert!(
            e.to_string()
                .contains("is a coordmap model, expected a locator"),
            "{e}"
        );
        let e = load(&max_locator(16, 8), ModelKind::CoordMap).unwrap_err();
        assert!(e.is_input(), "{e}");
        let e = load(b"not an onnx file", ModelKind::CoordMap).unwrap_err();
        assert!(
            e.is_input() && e.to_string().contains("not a loadable ONNX model"),
            "{e}"
        );
        // Metadata that contradicts the graph: 32 declared, 16 in the graph.
        let mut meta = crate::onnx_fixture::coordmap_metadata(32, 1.5, "00");
        let bytes =
            crate::onnx_fixture::model("Identity", None, &[-1, 3, 16, 16], &[-1, 3, 16, 16], &meta);
        let e = load(&bytes, ModelKind::CoordMap).unwrap_err();
        assert!(e.to_string().contains("expected [N, 3, 32, 32]"), "{e}");
        // A layout with the amodal plane needs four output channels.
        let mut amodal = crate::onnx_fixture::coordmap_metadata(32, 1.5, "00");
        amodal.retain(|(k, _)| *k != "incusreg.output_layout");
        amodal.push(("incusreg.output_layout", "mask,mu,nu,amodal".into()));
        let bytes = crate::onnx_fixture::model(
            "Identity",
            None,
            &[-1, 3, 32, 32],
            &[-1, 3, 32, 32],
            &amodal,
        );
        let e = load(&bytes, ModelKind::CoordMap).unwrap_err();
        assert!(e.to_string().contains("expected [N, 4, 32, 32]"), "{e}");
        meta.retain(|(k, _)| *k != "incusreg.crop_scale");
        let bytes =
            crate::onnx_fixture::model("Identity", None, &[-1, 3, 32, 32], &[-1, 3, 32, 32], &meta);
        let e = load(&bytes, ModelKind::CoordMap).unwrap_err();
        assert!(
            e.to_string().contains("incusreg.crop_scale is missing"),
            "{e}"
        );
        let missing = Network::load(
            &ModelSource::File("/nonexistent/m.onnx".into()),
            ModelKind::CoordMap,
            &opts,
        );
        assert!(
            missing
                .err()
                .unwrap()
                .to_string()
                .starts_with("/nonexistent/m.onnx: ")
        );
    }
}
