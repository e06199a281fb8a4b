//! Stage 1: where the incus is in the frame — the locator network's most confident blobs on the
//! downscaled frame, a given mask's largest component, or a given box.

use image::RgbImage;

use super::Estimator;
use crate::{BBox, InferError, Mask, downscale_area};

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
}

/// The boxes the crop may be built from, best first, and the locator's blobs' mean
/// probabilities (most confident first; empty without the locator).
pub(super) struct Candidates {
    pub boxes: Vec<BBox>,
    pub blob_means: Vec<f32>,
}

impl Hint<'_> {
    /// Why there is no box to crop from.
    pub(super) fn nothing_found(&self) -> &'static str {
        match self {
            Hint::Locate => "the locator found no incus in the frame",
            Hint::Mask(_) | Hint::MaskWithBBox(..) => "the mask is empty",
            Hint::BBox(_) => "the bbox lies outside the frame",
        }
    }

    /// The mask given with the frame, if any.
    pub(super) fn mask(&self) -> Option<&Mask> {
        match self {
            Hint::Mask(m) | Hint::MaskWithBBox(m, _) => Some(m),
            _ => None,
        }
    }
}

impl Estimator {
    /// The candidate boxes of a frame: with the locator, its `locate_candidates` most confident
    /// blobs.
    pub(super) fn locate(
        &mut self,
        frame: &RgbImage,
        hint: Hint<'_>,
    ) -> Result<Candidates, InferError> {
        let (fw, fh) = frame.dimensions();
        let one = |b: Option<BBox>| Candidates {
            boxes: b.into_iter().collect(),
            blob_means: Vec::new(),
        };
        Ok(match hint {
            Hint::BBox(b) => one(Some(b)),
            Hint::Mask(m) => one(m.bbox_in_frame(fw, fh).map(|(b, _)| b)),
            Hint::MaskWithBBox(_, b) => one(Some(b)),
            Hint::Locate => {
                self.load_locator()?;
                let loc = self.locator.as_mut().expect("loaded above");
                let (w, h) = (loc.meta.input_width, loc.meta.input_height);
                let input = downscale_area(frame, w, h, loc.meta.mean, loc.meta.std);
                let p = loc.run(&input, 1)?;
                let mask = Mask::from_probabilities(w, h, &p, self.options.mask_threshold);
                let ranked = mask.components_by_confidence(&p);
                Candidates {
                    boxes: ranked
                        .iter()
                        .take(self.options.locate_candidates.max(1))
                        .map(|(c, _)| mask.component_bbox(c, fw, fh))
                        .collect(),
                    blob_means: ranked.iter().map(|&(_, mean)| mean).collect(),
                }
            }
        })
    }
}
