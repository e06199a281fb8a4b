//! The settings of the pose pipeline.

use incusreg_pnp::PnpOptions;

use crate::SessionOptions;
use crate::prior::ViewingPrior;
use crate::select::SelectOptions;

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
    /// (`crate::select`); `None` keeps the PnP pose.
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
