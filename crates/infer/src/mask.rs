//! Binary masks (a hand-drawn incus mask, the locator's thresholded output) and their
//! 8-connected components, ranked by size or by the locator's confidence.

use crate::BBox;

/// A mask image's pixel (and a numeric mask array's value, from Python) is inside when it is above
/// this: half an 8-bit image's range, so a JPEG-like ramp at a hand-drawn edge is not counted as
/// half in, and the same hand_mask.png selects the same pixels through `--mask` and through
/// Python's `mask=` (docs/output.md, "Masks").
pub const MASK_INSIDE_ABOVE: u8 = 127;

/// A binary mask over a pixel grid (frame, or the locator's downscaled grid).
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub data: Vec<bool>,
}

/// One 8-connected component of a mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    pub pixels: usize,
    /// Inclusive pixel index bounds.
    pub col_min: usize,
    pub col_max: usize,
    pub row_min: usize,
    pub row_max: usize,
}

impl Mask {
    /// Pixels of a probability map above `threshold`.
    pub fn from_probabilities(width: usize, height: usize, p: &[f32], threshold: f32) -> Mask {
        Mask {
            width,
            height,
            data: p.iter().map(|&x| x > threshold).collect(),
        }
    }

    /// An 8-bit grey (or any) image read as a mask: luma > [`MASK_INSIDE_ABOVE`] is inside.
    pub fn from_luma(img: &image::GrayImage) -> Mask {
        Mask {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img
                .as_raw()
                .iter()
                .map(|&v| v > MASK_INSIDE_ABOVE)
                .collect(),
        }
    }

    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// Whether the continuous frame point `(x, y)` falls in a set pixel.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        if !(x >= 0.0 && y >= 0.0) {
            return false;
        }
        let (c, r) = (x as usize, y as usize);
        c < self.width && r < self.height && self.data[r * self.width + c]
    }

    /// The largest 8-connected component (ties: the first in raster order), `None` when empty.
    pub fn largest_component(&self) -> Option<Component> {
        self.components().into_iter().next()
    }

    /// All 8-connected components, largest first (ties: the first in raster order).
    pub fn components(&self) -> Vec<Component> {
        let (mut found, _) = self.labelled();
        // A stable sort keeps raster order among equals.
        found.sort_by_key(|c| std::cmp::Reverse(c.pixels));
        found
    }

    /// The 8-connected components of a mask thresholded from the probability map `p` (same grid),
    /// each with the mean of `p` over its pixels, most confident first (ties: the larger, then the
    /// first in raster order); blobs smaller than [`Mask::MIN_SHARE_OF_LARGEST`] of the largest
    /// come after all the others, in the same order.
    ///
    /// This is how the locator's blobs are ranked. On an unseen patient a bone surface can come
    /// out larger than the incus but lukewarm, while the network is sure of the incus itself:
    /// over 61 re-views of each held-out case the most confident blob was the incus wherever a
    /// blob was, and the largest one in only 20–34 of 6088's (docs/experiments/2026-12-13-locator-blobs.md, "Which of the
    /// locator's blobs"). The mean of a small blob is a noisy figure, though: a weak locator's
    /// flat response (the phantom demo's, all under 0.8) leaves specks whose few pixels average
    /// higher than the object's.
    pub fn components_by_confidence(&self, p: &[f32]) -> Vec<(Component, f32)> {
        assert_eq!(p.len(), self.data.len(), "one probability per mask pixel");
        let (found, labels) = self.labelled();
        let mut sums = vec![0.0f64; found.len()];
        for (&l, &v) in labels.iter().zip(p) {
            if l != u32::MAX {
                sums[l as usize] += v as f64;
            }
        }
        let mut ranked: Vec<(Component, f32)> = found
            .into_iter()
            .zip(sums)
            .map(|(c, sum)| (c, (sum / c.pixels as f64) as f32))
            .collect();
        let largest = ranked.iter().map(|(c, _)| c.pixels).max().unwrap_or(0);
        let substantial =
            |c: &Component| c.pixels as f64 >= Self::MIN_SHARE_OF_LARGEST * largest as f64;
        ranked.sort_by(|a, b| {
            substantial(&b.0)
                .cmp(&substantial(&a.0))
                .then(b.1.total_cmp(&a.1))
                .then(b.0.pixels.cmp(&a.0.pixels))
        });
        ranked
    }

    /// In [`Mask::components_by_confidence`], a blob under this share of the largest one's area
    /// competes only with the others as small. On the held-out frames the incus's blob was at
    /// least 0.25 of the largest wherever it was the most confident; the phantom demo's wrong
    /// speck is 0.10.
    pub const MIN_SHARE_OF_LARGEST: f64 = 0.15;

    /// The components in raster order of their first pixel, and each pixel's component index
    /// (`u32::MAX` outside the mask).
    fn labelled(&self) -> (Vec<Component>, Vec<u32>) {
        let (w, h) = (self.width, self.height);
        let mut labels = vec![u32::MAX; w * h];
        let mut found: Vec<Component> = Vec::new();
        let mut stack = Vec::new();
        for start in 0..w * h {
            if !self.data[start] || labels[start] != u32::MAX {
                continue;
            }
            let label = found.len() as u32;
            labels[start] = label;
            stack.push(start);
            let mut comp = Component {
                pixels: 0,
                col_min: usize::MAX,
                col_max: 0,
                row_min: usize::MAX,
                row_max: 0,
            };
            while let Some(p) = stack.pop() {
                let (c, r) = (p % w, p / w);
                comp.pixels += 1;
                comp.col_min = comp.col_min.min(c);
                comp.col_max = comp.col_max.max(c);
                comp.row_min = comp.row_min.min(r);
                comp.row_max = comp.row_max.max(r);
                for dr in -1i64..=1 {
                    for dc in -1i64..=1 {
                        let (nc, nr) = (c as i64 + dc, r as i64 + dr);
                        if nc < 0 || nr < 0 || nc >= w as i64 || nr >= h as i64 {
                            continue;
                        }
                        let q = nr as usize * w + nc as usize;
                        if self.data[q] && labels[q] == u32::MAX {
                            labels[q] = label;
                            stack.push(q);
                        }
                    }
                }
            }
            found.push(comp);
        }
        (found, labels)
    }

    /// A component's tight bbox (pixel squares) in the coordinates of a frame of
    /// `frame_w × frame_h` that this mask's grid covers uniformly.
    pub fn component_bbox(&self, comp: &Component, frame_w: u32, frame_h: u32) -> BBox {
        let sx = frame_w as f64 / self.width as f64;
        let sy = frame_h as f64 / self.height as f64;
        BBox {
            x: comp.col_min as f64 * sx,
            y: comp.row_min as f64 * sy,
            w: (comp.col_max + 1 - comp.col_min) as f64 * sx,
            h: (comp.row_max + 1 - comp.row_min) as f64 * sy,
        }
    }

    /// The tight bbox (pixel squares) of the largest component, in the coordinates of a frame of
    /// `frame_w × frame_h` that this mask's grid covers uniformly.
    pub fn bbox_in_frame(&self, frame_w: u32, frame_h: u32) -> Option<(BBox, Component)> {
        let comp = self.largest_component()?;
        Some((self.component_bbox(&comp, frame_w, frame_h), comp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn largest_component_and_its_frame_bbox() {
        let mut m = Mask {
            width: 10,
            height: 5,
            data: vec![false; 50],
        };
        for &(c, r) in &[(0, 0), (1, 1), (6, 2), (7, 2), (8, 3), (7, 4), (6, 3)] {
            m.data[r * 10 + c] = true;
        }
        let comp = m.largest_component().unwrap();
        assert_eq!(comp.pixels, 5);
        assert_eq!(
            (comp.col_min, comp.col_max, comp.row_min, comp.row_max),
            (6, 8, 2, 4)
        );
        // The mask grid is 10× coarser than a 100×50 frame.
        let (b, _) = m.bbox_in_frame(100, 50).unwrap();
        assert_eq!(
            b,
            BBox {
                x: 60.0,
                y: 20.0,
                w: 30.0,
                h: 30.0
            }
        );
        let empty = Mask {
            width: 3,
            height: 3,
            data: vec![false; 9],
        };
        assert!(empty.largest_component().is_none());
    }

    #[test]
    fn blobs_rank_by_mean_probability_not_size() {
        // A large lukewarm blob (9 pixels at 0.6), a smaller confident one (4 at 0.95) and a
        // single pixel at 0.7.
        let (w, h) = (12, 5);
        let mut p = vec![0.1f32; w * h];
        for r in 0..3 {
            for c in 0..3 {
                p[r * w + c] = 0.6;
            }
        }
        for r in 1..3 {
            for c in 6..8 {
                p[r * w + c] = 0.95;
            }
        }
        p[4 * w + 11] = 0.7;
        let m = Mask::from_probabilities(w, h, &p, 0.5);
        let ranked = m.components_by_confidence(&p);
        let got: Vec<(usize, usize, f32)> = ranked
            .iter()
            .map(|(c, mean)| (c.pixels, c.col_min, *mean))
            .collect();
        assert_eq!(got.len(), 3);
        assert_eq!((got[0].0, got[0].1), (4, 6));
        assert_abs_diff_eq!(got[0].2, 0.95, epsilon = 1e-6);
        // The single pixel is surer than the lukewarm blob, but a ninth of its size: after it.
        assert_eq!((got[1].0, got[1].1), (9, 0));
        assert_abs_diff_eq!(got[1].2, 0.6, epsilon = 1e-6);
        assert_eq!((got[2].0, got[2].1), (1, 11));
        // The size order is unchanged.
        let by_size: Vec<usize> = m.components().iter().map(|c| c.pixels).collect();
        assert_eq!(by_size, vec![9, 4, 1]);
        // Equal means: the larger first.
        let q: Vec<f32> = m.data.iter().map(|&b| if b { 0.8 } else { 0.0 }).collect();
        let sizes: Vec<usize> = m
            .components_by_confidence(&q)
            .iter()
            .map(|(c, _)| c.pixels)
            .collect();
        assert_eq!(sizes, vec![9, 4, 1]);
    }
}
