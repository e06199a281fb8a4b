//! What the pipeline gives for one frame.

use incusreg_pnp::PnpResult;
use nalgebra::{Point2, Point3};

use super::{Located, Refinement, RegionSummary};
use crate::trust::Trust;
use crate::{BBox, Crop};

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
    /// Hypotheses, render-and-compare scoring and refinement, and the region term (0 when off).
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
    /// What the region term did, when `refine = region` and there was a pose to refine.
    pub region: Option<RegionSummary>,
    /// What the locator saw, when it placed the crop.
    pub located: Option<Located>,
    /// Whether the pose may be shown as right, and why not (`crate::trust`).
    pub trust: Trust,
    pub timings: Timings,
}

/// Why a frame has no pose.
#[derive(Debug, Clone, PartialEq)]
pub struct NotFound {
    pub reason: String,
}

impl FrameEstimate {
    /// A frame nothing has been found in yet.
    pub(crate) fn empty() -> FrameEstimate {
        FrameEstimate {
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
            region: None,
            located: None,
            trust: Trust::not_found("nothing found yet"),
            timings: Timings::default(),
        }
    }
}
