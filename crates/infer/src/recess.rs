//! The facial recess as a second landmark (issue 9, item 4).
//!
//! In a cochlear-implant view the facial recess — the dark opening the surgeon drills — lies between
//! the facial nerve and the chorda tympani, two structures of the patient's CT that surgery does not
//! move. Their projections at a pose bound where the recess must appear, with a lever arm of several
//! millimetres against ≈ 1 mm for the visible incus patch. The cue needs no training (so nothing to
//! over-fit on three frames): at the right pose the region between the two projections contains the
//! darkest part of the frame.
//!
//! At a pose, on a frame downscaled by [`RecessCue::DOWNSCALE`]: N and C are the rendered masks of
//! nerve and chorda; for every other pixel p, n(p) and c(p) are its nearest N and C pixels (exact
//! Euclidean distance transforms with feature indices, Felzenszwalb & Huttenlocher, "Distance
//! transforms of sampled functions", ToC 2012). p lies *between* them when
//! `|p − n| + |p − c| ≤ 1.15 |n − c|` (near the segment joining them) and `|n − c| ≤ 4 mm` (a
//! recess, not the far ends of two diverging nerves). The cost is the 5th percentile of the
//! luminance over that gap divided by the frame's median luminance: low when the gap holds a dark
//! opening.
//!
//! Measured on the three shared frames (docs/pose_refinement.md): at the true pose the cost is
//! 0.457 / 0.475 / 0.535; random 20° rotations about the ossicles' centroid score worse in 92 / 100 /
//! 58 % of draws, 45° in 83 / 92 / 75 %.

use image::RgbImage;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{RenderOptions, SceneMesh, render};

use crate::InferError;
use crate::distance::nearest_feature;

/// A mesh of the patient's CT (vertices in mm, CT frame).
#[derive(Debug, Clone)]
pub struct Structure {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// The facial nerve and chorda tympani of a patient, for the recess cue.
#[derive(Debug, Clone)]
pub struct RecessAnatomy {
    pub nerve: Structure,
    pub chorda: Structure,
}

/// One frame's luminance, downscaled, with the patient's nerve and chorda.
#[derive(Debug, Clone)]
pub struct RecessCue<'a> {
    anatomy: &'a RecessAnatomy,
    /// Mean luma per cue pixel; NaN where the frame has no image (any source pixel pure black:
    /// the fill of a warped re-view or a microscope's black vignette).
    lum: Vec<f32>,
    width: usize,
    height: usize,
    median: f32,
}

/// `|p − n| + |p − c| ≤ BETWEEN |n − c|`.
const BETWEEN: f64 = 1.15;
/// Largest nerve–chorda distance (mm) still counted as the recess.
const MAX_GAP_MM: f64 = 4.0;
/// The percentile of the gap's luminance.
const PERCENTILE: f64 = 5.0;
/// Fewest gap pixels for a cost.
const MIN_GAP_PIXELS: usize = 5;

impl<'a> RecessCue<'a> {
    /// Frame pixels per cue pixel (a 1920 × 1080 frame becomes 240 × 135).
    pub const DOWNSCALE: u32 = 8;

    pub fn new(frame: &RgbImage, anatomy: &'a RecessAnatomy) -> Result<RecessCue<'a>, InferError> {
        let s = Self::DOWNSCALE as usize;
        let (fw, fh) = (frame.width() as usize, frame.height() as usize);
        let (width, height) = (fw / s, fh / s);
        if width < 8 || height < 8 {
            return Err(InferError::InvalidInput(format!(
                "the frame ({fw}×{fh}) is too small for the recess cue"
            )));
        }
        let mut lum = vec![0f32; width * height];
        let raw = frame.as_raw();
        for (j, row) in lum.chunks_mut(width).enumerate() {
            for (i, out) in row.iter_mut().enumerate() {
                let mut sum = 0f32;
                let mut blank = false;
                for y in j * s..(j + 1) * s {
                    let base = (y * fw + i * s) * 3;
                    for px in raw[base..base + 3 * s].chunks_exact(3) {
                        blank |= px == [0, 0, 0];
                        // Rec. 601 luma.
                        sum += 0.299 * px[0] as f32 + 0.587 * px[1] as f32 + 0.114 * px[2] as f32;
                    }
                }
                *out = if blank {
                    f32::NAN
                } else {
                    sum / (s * s) as f32
                };
            }
        }
        let mut sorted: Vec<f32> = lum.iter().copied().filter(|x| !x.is_nan()).collect();
        // A frame mostly without image (a re-view panned far) has no reliable median: the cue
        // then abstains (`cost` is `None`).
        let median = if sorted.len() < width * height / 4 {
            f32::NAN
        } else {
            let mid = sorted.len() / 2;
            let (_, m, _) = sorted.select_nth_unstable_by(mid, f32::total_cmp);
            m.max(1.0)
        };
        Ok(RecessCue {
            anatomy,
            lum,
            width,
            height,
            median,
        })
    }

    /// The cost of `pose` (camera from CT, the frame camera `k`); `None` when nerve or chorda is
    /// not in view or the gap between them is empty or mostly off the image.
    pub fn cost(&self, pose: &Pose, k: &Intrinsics) -> Result<Option<f64>, InferError> {
        if self.median.is_nan() {
            return Ok(None);
        }
        let cam = k.downscaled(Self::DOWNSCALE, self.width as u32, self.height as u32);
        cam.validate()
            .map_err(|e| InferError::InvalidInput(e.to_string()))?;
        let mask = |m: &Structure| -> Result<Vec<bool>, InferError> {
            let r = render(
                &[SceneMesh {
                    vertices: &m.vertices,
                    triangles: &m.triangles,
                    pose: *pose,
                    attributes: None,
                }],
                &cam,
                None,
                RenderOptions::visibility(),
            )
            .map_err(|e| InferError::InvalidInput(format!("recess cue: {e}")))?;
            Ok(r.mask())
        };
        let (n, c) = (mask(&self.anatomy.nerve)?, mask(&self.anatomy.chorda)?);
        let (Some(near_n), Some(near_c)) = (
            nearest_feature(&n, self.width, self.height),
            nearest_feature(&c, self.width, self.height),
        ) else {
            return Ok(None);
        };
        // Depth of the pose's origin sets the pixel size; the origin is inside the ossicles.
        let px_per_mm = cam.fx / pose.translation.z.max(1e-6);
        let max_gap = MAX_GAP_MM * px_per_mm;
        let w = self.width;
        let xy = |q: u32| ((q as usize % w) as f64, (q as usize / w) as f64);
        let mut gap: Vec<f32> = Vec::new();
        let mut blank = 0usize;
        for p in 0..n.len() {
            if n[p] || c[p] {
                continue;
            }
            let (pn, pc, pp) = (xy(near_n[p]), xy(near_c[p]), xy(p as u32));
            let d = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).hypot(a.1 - b.1);
            let span = d(pn, pc);
            if span <= max_gap && d(pp, pn) + d(pp, pc) <= BETWEEN * span {
                if self.lum[p].is_nan() {
                    blank += 1;
                } else {
                    gap.push(self.lum[p]);
                }
            }
        }
        // A gap mostly off the image says nothing.
        if gap.len() < MIN_GAP_PIXELS || blank > gap.len() {
            return Ok(None);
        }
        let rank = ((PERCENTILE / 100.0) * (gap.len() - 1) as f64).round() as usize;
        let (_, v, _) = gap.select_nth_unstable_by(rank, f32::total_cmp);
        Ok(Some((*v / self.median) as f64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two bars with a dark square between them: the pose that puts the bars around the square
    /// scores lower than one that puts them over bright tissue.
    #[test]
    fn the_gap_over_a_dark_opening_costs_less() {
        use nalgebra::{Rotation3, Vector3};
        let bar = |x: f64| {
            let mut vertices = Vec::new();
            for (dx, dy) in [(-0.2, -1.0), (0.2, -1.0), (0.2, 1.0), (-0.2, 1.0)] {
                vertices.push([x + dx, dy, 0.0]);
            }
            Structure {
                vertices,
                triangles: vec![[0, 1, 2], [0, 2, 3]],
            }
        };
        let anatomy = RecessAnatomy {
            nerve: bar(-1.0),
            chorda: bar(1.0),
        };
        let k = Intrinsics::new(5000.0, 5000.0, 320.0, 240.0, 640, 480).unwrap();
        // A bright frame with a dark 60-pixel square at the centre.
        let frame = RgbImage::from_fn(640, 480, |x, y| {
            if (290..350).contains(&x) && (210..270).contains(&y) {
                image::Rgb([20, 10, 10])
            } else {
                image::Rgb([200, 120, 110])
            }
        });
        let cue = RecessCue::new(&frame, &anatomy).unwrap();
        let at = |x: f64| Pose::new(Rotation3::identity(), Vector3::new(x, 0.0, 100.0));
        let centred = cue.cost(&at(0.0), &k).unwrap().unwrap();
        let shifted = cue.cost(&at(-3.5), &k).unwrap().unwrap();
        assert!(centred < 0.3 && shifted > 0.9, "{centred} vs {shifted}");
        // Out of view: no cost.
        assert!(cue.cost(&at(100.0), &k).unwrap().is_none());
    }
}
