//! Stage 2: the zoomed crop of the full-resolution frame (docs/model_contract.md) and the
//! coordinate-map network on it. The locator's most confident blob is not always the incus (on
//! unseen patients a bright bone edge can win): when the network sees no incus in its crop, the
//! next candidates are tried in turn.

use image::RgbImage;

use super::tta::{dihedral_batch, dihedral_mean};
use super::{Estimator, Located};
use crate::{BBox, Crop, InferError};

/// The crop kept and what the network saw in it.
pub(super) struct Cropped {
    /// The candidate's rank (0: the first).
    pub rank: usize,
    pub bbox: BBox,
    pub crop: Crop,
    /// `[C, S, S]`: visibility, μ, ν (and the amodal silhouette when the score uses it).
    pub output: Vec<f32>,
}

impl Estimator {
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
        // The amodal plane serves the render-and-compare score and the trust decision's size
        // check; otherwise the model's switch skips the decoders that make it.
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

    /// Whether this frame compares renders with the amodal silhouette: the refinement's score
    /// unless a depth is measured; without refinement, the trust decision's size check when the
    /// model carries a trust calibration that can trust a pose. Without one, or with one whose
    /// threshold is 1 (the shipped model's), no pose is trusted, so the check would decide
    /// nothing and the decoders are skipped: a quarter of the shipped network's time on one
    /// thread (29 → 21 ms a crop, 2026-12-22). The calibration's features read the visible
    /// silhouette only, so its probability is the same either way.
    pub(super) fn uses_amodal(&self) -> bool {
        match &self.options.refine {
            Some(r) => r.score.uses_amodal(),
            None => self
                .coordmap
                .meta
                .trust
                .as_ref()
                .is_some_and(|c| c.trusts_some_pose()),
        }
    }

    /// The first candidate box where the network sees an incus, else the first (the most
    /// confident). `boxes` is not empty.
    pub(super) fn crop_first_seen(
        &mut self,
        frame: &RgbImage,
        boxes: &[BBox],
    ) -> Result<Cropped, InferError> {
        let s = self.coordmap.meta.input_width;
        let thr = self.options.mask_threshold;
        let mut kept: Option<Cropped> = None;
        for (rank, &bbox) in boxes.iter().enumerate() {
            let (crop, output) = self.run_crop(frame, &bbox)?;
            let sees = network_sees_incus(&output, s, thr);
            if sees || kept.is_none() {
                kept = Some(Cropped {
                    rank,
                    bbox,
                    crop,
                    output,
                });
            }
            if sees {
                break;
            }
        }
        Ok(kept.expect("at least one candidate"))
    }
}

impl Located {
    /// The locator's report of a frame whose crop came from the blob of `rank` (`None` without
    /// the locator's blobs). The runner-up is the blob ranked next, tried or not, or the first
    /// when a later one won.
    pub(super) fn of_rank(blob_means: &[f32], rank: usize) -> Option<Located> {
        blob_means.get(rank).map(|&mean| Located {
            blobs: blob_means.len(),
            chosen: rank,
            mean_probability: mean,
            runner_up_mean_probability: blob_means.get(if rank == 0 { 1 } else { 0 }).copied(),
        })
    }
}

/// Whether the coordinate-map network sees an incus in a crop: at least 1 % of its pixels
/// visible (the visible part of a training crop is at least 4 %, and on an unseen patient the
/// network under-segments).
fn network_sees_incus(out: &[f32], s: usize, threshold: f32) -> bool {
    let visible = out[..s * s].iter().filter(|&&p| p > threshold).count();
    100 * visible >= s * s
}
