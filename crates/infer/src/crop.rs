//! Pre-processing: the zoomed square crop of the model contract, its exact inverse mapping, the
//! downscaled frame for the locator, and normalisation.
//!
//! Coordinates are continuous frame pixels: pixel (column c, row r) covers `[c, c+1) × [r, r+1)`
//! and its centre is `(c + 0.5, r + 0.5)` (DEVELOPERS.md). Both the training code and this
//! crate implement exactly the geometry of docs/model_contract.md, so that a crop pixel's
//! (μ, ν) is attached to the frame position the network saw.

use image::RgbImage;
use rayon::prelude::*;

use crate::InferError;

/// An axis-aligned box in continuous frame coordinates (x, y = left/top edge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BBox {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl BBox {
    /// A finite box of positive size.
    pub fn new(x: f64, y: f64, w: f64, h: f64) -> Result<BBox, InferError> {
        if !(x.is_finite() && y.is_finite() && w.is_finite() && h.is_finite())
            || w <= 0.0
            || h <= 0.0
        {
            return Err(InferError::InvalidInput(format!(
                "bbox {x},{y},{w},{h} must be finite with positive width and height"
            )));
        }
        Ok(BBox { x, y, w, h })
    }

    /// Parse `x,y,w,h`.
    pub fn parse(s: &str) -> Result<BBox, InferError> {
        let v: Vec<f64> = s
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| {
                InferError::InvalidInput(format!("--bbox {s:?}: expected four numbers x,y,w,h"))
            })?;
        if v.len() != 4 {
            return Err(InferError::InvalidInput(format!(
                "--bbox {s:?}: expected four numbers x,y,w,h"
            )));
        }
        BBox::new(v[0], v[1], v[2], v[3])
    }

    /// Whether the box overlaps the frame `[0, width) × [0, height)`.
    pub fn overlaps(&self, width: u32, height: u32) -> bool {
        self.x < width as f64
            && self.y < height as f64
            && self.x + self.w > 0.0
            && self.y + self.h > 0.0
    }
}

/// The square crop: side `side` (frame pixels) from top-left `(x0, y0)`, sampled on `size × size`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crop {
    pub x0: f64,
    pub y0: f64,
    pub side: f64,
    pub size: usize,
}

impl Crop {
    /// The contract's crop of a bbox: side `s = crop_scale · max(w, h)`, centred on the bbox centre.
    pub fn from_bbox(bbox: &BBox, crop_scale: f64, size: usize) -> Crop {
        let side = crop_scale * bbox.w.max(bbox.h);
        let (cx, cy) = (bbox.x + bbox.w / 2.0, bbox.y + bbox.h / 2.0);
        Crop {
            x0: cx - side / 2.0,
            y0: cy - side / 2.0,
            side,
            size,
        }
    }

    /// Frame coordinates of the centre of crop pixel (column `i`, row `j`):
    /// `(x0 + (i + 0.5)·s/S, y0 + (j + 0.5)·s/S)`. Also valid for fractional `i`, `j`.
    #[inline]
    pub fn pixel_to_frame(&self, i: f64, j: f64) -> (f64, f64) {
        let step = self.side / self.size as f64;
        (self.x0 + (i + 0.5) * step, self.y0 + (j + 0.5) * step)
    }

    /// The inverse of [`Crop::pixel_to_frame`]: the (fractional) crop pixel index at a frame point.
    #[inline]
    pub fn frame_to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        let inv = self.size as f64 / self.side;
        ((x - self.x0) * inv - 0.5, (y - self.y0) * inv - 0.5)
    }

    /// Sample the frame into a normalised `[3, S, S]` tensor (channel-major), each sample the
    /// bilinear interpolation of pixel centres with zero padding outside the frame (as torch
    /// `grid_sample(padding_mode="zeros", align_corners=False)` and `cv2.remap` with a black
    /// constant border), in `x/255` units, then `(v − mean) / std`.
    pub fn sample(&self, frame: &RgbImage, mean: [f32; 3], std: [f32; 3], out: &mut [f32]) {
        let s = self.size;
        assert_eq!(out.len(), 3 * s * s, "output buffer must hold 3×S×S values");
        let (w, h) = (frame.width() as i64, frame.height() as i64);
        let raw = frame.as_raw();
        let px = |c: i64, r: i64, ch: usize| -> f32 {
            if c < 0 || r < 0 || c >= w || r >= h {
                0.0
            } else {
                raw[((r * w + c) * 3) as usize + ch] as f32
            }
        };
        for j in 0..s {
            for i in 0..s {
                let (x, y) = self.pixel_to_frame(i as f64, j as f64);
                // Pixel centres sit at +0.5: shift to index space before interpolating.
                let (u, v) = (x - 0.5, y - 0.5);
                let (c0, r0) = (u.floor(), v.floor());
                let (fu, fv) = ((u - c0) as f32, (v - r0) as f32);
                let (c0, r0) = (c0 as i64, r0 as i64);
                for ch in 0..3 {
                    let top = px(c0, r0, ch) * (1.0 - fu) + px(c0 + 1, r0, ch) * fu;
                    let bottom = px(c0, r0 + 1, ch) * (1.0 - fu) + px(c0 + 1, r0 + 1, ch) * fu;
                    let value = (top * (1.0 - fv) + bottom * fv) / 255.0;
                    out[ch * s * s + j * s + i] = (value - mean[ch]) / std[ch];
                }
            }
        }
    }
}

/// Downscale a frame to `width × height` by area averaging (each output pixel the mean of the
/// frame area it covers, fractional pixels weighted by coverage; `cv2.INTER_AREA` for
/// downscaling), normalised into a `[3, height, width]` tensor.
pub fn downscale_area(
    frame: &RgbImage,
    width: usize,
    height: usize,
    mean: [f32; 3],
    std: [f32; 3],
) -> Vec<f32> {
    let (fw, fh) = (frame.width() as usize, frame.height() as usize);
    if width > 0 && height > 0 && fw % width == 0 && fh % height == 0 {
        return downscale_blocks(frame, width, height, mean, std);
    }
    let xs = area_weights(fw, width);
    let ys = area_weights(fh, height);
    let raw = frame.as_raw();
    let stride = fw * 3;
    // Vertical pass first, on whole contiguous rows (vectorises): each output row the weighted sum
    // of the frame rows it covers, interleaved RGB; then the horizontal pass on those few rows.
    let plane = width * height;
    let mut rows = vec![0f32; height * width * 3];
    rows.par_chunks_mut(width * 3)
        .zip(ys.par_iter())
        .for_each(|(row, taps)| {
            let mut acc = vec![0f32; stride];
            for &(r, wt) in taps {
                let src = &raw[r * stride..(r + 1) * stride];
                for (a, &v) in acc.iter_mut().zip(src) {
                    *a += v as f32 * wt;
                }
            }
            for (i, taps) in xs.iter().enumerate() {
                let mut sum = [0f32; 3];
                for &(c, wt) in taps {
                    for ch in 0..3 {
                        sum[ch] += acc[c * 3 + ch] * wt;
                    }
                }
                row[i * 3..i * 3 + 3].copy_from_slice(&sum);
            }
        });
    let mut out = vec![0f32; 3 * plane];
    for p in 0..plane {
        for ch in 0..3 {
            out[ch * plane + p] = (rows[p * 3 + ch] / 255.0 - mean[ch]) / std[ch];
        }
    }
    out
}

/// The integer-factor case of [`downscale_area`] (1920×1080 → 192×108 is 10 × 10): plain block
/// means with integer sums, each frame byte read once, rows of blocks in parallel.
fn downscale_blocks(
    frame: &RgbImage,
    width: usize,
    height: usize,
    mean: [f32; 3],
    std: [f32; 3],
) -> Vec<f32> {
    let (fw, fh) = (frame.width() as usize, frame.height() as usize);
    let (bx, by) = (fw / width, fh / height);
    let raw = frame.as_raw();
    let norm = 1.0 / (255.0 * (bx * by) as f32);
    let mut sums = vec![0u32; height * width * 3];
    sums.par_chunks_mut(width * 3)
        .enumerate()
        .for_each(|(j, acc)| {
            for r in j * by..(j + 1) * by {
                let row = &raw[r * fw * 3..(r + 1) * fw * 3];
                for (i, block) in row.chunks_exact(bx * 3).enumerate() {
                    let (mut a, mut b, mut c) = (0u32, 0u32, 0u32);
                    for px in block.chunks_exact(3) {
                        a += px[0] as u32;
                        b += px[1] as u32;
                        c += px[2] as u32;
                    }
                    acc[i * 3] += a;
                    acc[i * 3 + 1] += b;
                    acc[i * 3 + 2] += c;
                }
            }
        });
    let plane = width * height;
    let mut out = vec![0f32; 3 * plane];
    for p in 0..plane {
        for ch in 0..3 {
            out[ch * plane + p] = (sums[p * 3 + ch] as f32 * norm - mean[ch]) / std[ch];
        }
    }
    out
}

/// For each of `n_out` output cells over `n_in` input pixels: the input pixels it covers and
/// their weights (coverage / cell size), so each cell's weights sum to one.
fn area_weights(n_in: usize, n_out: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = n_in as f64 / n_out as f64;
    (0..n_out)
        .map(|o| {
            let (a, b) = (o as f64 * scale, (o + 1) as f64 * scale);
            let first = a.floor() as usize;
            let last = (b.ceil() as usize).min(n_in);
            (first..last)
                .filter_map(|p| {
                    let cover = (b.min(p as f64 + 1.0) - a.max(p as f64)).max(0.0);
                    (cover > 1e-12).then_some((p, (cover / scale) as f32))
                })
                .collect()
        })
        .collect()
}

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

    /// An 8-bit grey (or any) image read as a mask: luma > 127 is inside.
    pub fn from_luma(img: &image::GrayImage) -> Mask {
        Mask {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.as_raw().iter().map(|&v| v > 127).collect(),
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
    /// blob was, and the largest one in only 20–34 of 6088's (docs/results.md, "Which of the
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
    fn crop_is_centred_square_scaled_by_the_larger_side() {
        let b = BBox::new(100.0, 200.0, 40.0, 20.0).unwrap();
        let c = Crop::from_bbox(&b, 1.5, 64);
        assert_abs_diff_eq!(c.side, 60.0);
        assert_abs_diff_eq!(c.x0, 120.0 - 30.0);
        assert_abs_diff_eq!(c.y0, 210.0 - 30.0);
        // The first and last pixel centres are half a step inside the crop's edges.
        let (x, y) = c.pixel_to_frame(0.0, 0.0);
        assert_abs_diff_eq!(x, 90.0 + 0.5 * 60.0 / 64.0);
        assert_abs_diff_eq!(y, 180.0 + 0.5 * 60.0 / 64.0);
        let (x, y) = c.pixel_to_frame(63.0, 63.0);
        assert_abs_diff_eq!(x, 150.0 - 0.5 * 60.0 / 64.0);
        assert_abs_diff_eq!(y, 240.0 - 0.5 * 60.0 / 64.0);
        // The crop's centre is the bbox centre.
        let (x, y) = c.pixel_to_frame(31.5, 31.5);
        assert_abs_diff_eq!(x, 120.0);
        assert_abs_diff_eq!(y, 210.0);
    }

    #[test]
    fn frame_to_pixel_inverts_pixel_to_frame() {
        let c = Crop::from_bbox(&BBox::new(-3.25, 7.5, 13.0, 29.0).unwrap(), 1.7, 48);
        for (i, j) in [(0.0, 0.0), (47.0, 0.0), (12.25, 33.5), (-2.0, 50.0)] {
            let (x, y) = c.pixel_to_frame(i, j);
            let (i2, j2) = c.frame_to_pixel(x, y);
            assert_abs_diff_eq!(i, i2, epsilon = 1e-9);
            assert_abs_diff_eq!(j, j2, epsilon = 1e-9);
        }
    }

    /// A crop that lands exactly on the pixel grid (side = S) reproduces the pixels exactly;
    /// an area outside the frame is black.
    #[test]
    fn crop_on_grid_copies_pixels_and_pads_black() {
        let frame = RgbImage::from_fn(20, 10, |c, r| {
            image::Rgb([(c * 10) as u8, (r * 20) as u8, 7])
        });
        // bbox 8×8 at (2, 1) with scale 1: side 8 = S, so pixel (i, j) samples frame pixel centre (2+i, 1+j).
        let crop = Crop::from_bbox(&BBox::new(2.0, 1.0, 8.0, 8.0).unwrap(), 1.0, 8);
        let mut out = vec![0f32; 3 * 64];
        crop.sample(&frame, [0.0; 3], [1.0; 3], &mut out);
        for j in 0..8 {
            for i in 0..8 {
                let p = frame.get_pixel(2 + i as u32, 1 + j as u32);
                for ch in 0..3 {
                    assert_abs_diff_eq!(
                        out[ch * 64 + j * 8 + i] * 255.0,
                        p[ch] as f32,
                        epsilon = 1e-3
                    );
                }
            }
        }
        // Entirely outside the frame: black, then normalised.
        let far = Crop::from_bbox(&BBox::new(100.0, 100.0, 4.0, 4.0).unwrap(), 1.0, 4);
        let mut out = vec![1f32; 3 * 16];
        far.sample(&frame, [0.5, 0.5, 0.5], [0.25, 0.25, 0.25], &mut out);
        assert!(out.iter().all(|&v| (v + 2.0).abs() < 1e-6));
    }

    /// Half-pixel offsets interpolate linearly between pixel centres; at the frame's edge the
    /// outside neighbour counts as black (zero padding).
    #[test]
    fn crop_interpolates_between_pixel_centres() {
        let frame = RgbImage::from_fn(4, 1, |c, _| {
            image::Rgb([[0u8, 100, 200, 250][c as usize], 0, 0])
        });
        // side 4 over S = 4 shifted by half a pixel: samples at x = 1.0, 2.0, 3.0, 4.0.
        let crop = Crop {
            x0: 0.5,
            y0: 0.0,
            side: 4.0,
            size: 4,
        };
        let mut out = vec![0f32; 3 * 16];
        crop.sample(&frame, [0.0; 3], [1.0; 3], &mut out);
        // Row j = 0 samples y = 0.5 (the row's centre); x = 1.0 is midway between pixels 0 and 1.
        let got: Vec<f32> = (0..4).map(|i| out[i] * 255.0).collect();
        let want = [50.0, 150.0, 225.0, 125.0];
        for (g, w) in got.iter().zip(want) {
            assert_abs_diff_eq!(*g, w, epsilon = 1e-3);
        }
        // Rows below the one-pixel-high frame mix with the black padding.
        assert_abs_diff_eq!(out[4] * 255.0, 0.0, epsilon = 1e-3);
    }

    #[test]
    fn area_downscale_averages_blocks() {
        let frame = RgbImage::from_fn(6, 4, |c, r| image::Rgb([(c + 10 * r) as u8, 0, 255]));
        let t = downscale_area(&frame, 3, 2, [0.0; 3], [1.0; 3]);
        // Output (0, 0) averages columns 0..2, rows 0..2: (0+1+10+11)/4 = 5.5.
        assert_abs_diff_eq!(t[0] * 255.0, 5.5, epsilon = 1e-3);
        assert_abs_diff_eq!(
            t[2] * 255.0,
            (4.0 + 5.0 + 14.0 + 15.0) / 4.0,
            epsilon = 1e-3
        );
        assert_abs_diff_eq!(
            t[3 + 2] * 255.0,
            (24.0 + 25.0 + 34.0 + 35.0) / 4.0,
            epsilon = 1e-3
        );
        assert!(t[12..18].iter().all(|&v| (v - 1.0).abs() < 1e-6));
        // The general (coverage-weighted) path agrees with the block path on an integer factor.
        let noisy = RgbImage::from_fn(12, 8, |c, r| {
            image::Rgb([(c * 37 + r * 11) as u8, (c * r) as u8, 200])
        });
        let blocks = downscale_area(&noisy, 4, 2, [0.1; 3], [0.5; 3]);
        let mut general = vec![0f32; blocks.len()];
        {
            let xs = area_weights(12, 4);
            let ys = area_weights(8, 2);
            for ch in 0..3 {
                for (j, ty) in ys.iter().enumerate() {
                    for (i, tx) in xs.iter().enumerate() {
                        let mut acc = 0f32;
                        for &(r, wy) in ty {
                            for &(c, wx) in tx {
                                acc += noisy.get_pixel(c as u32, r as u32)[ch] as f32 * wx * wy;
                            }
                        }
                        general[ch * 8 + j * 4 + i] = (acc / 255.0 - 0.1) / 0.5;
                    }
                }
            }
        }
        for (a, b) in blocks.iter().zip(&general) {
            assert_abs_diff_eq!(a, b, epsilon = 1e-5);
        }
        // A non-integer factor keeps the mean of a constant image.
        let flat = RgbImage::from_pixel(7, 5, image::Rgb([90, 90, 90]));
        let t = downscale_area(&flat, 3, 2, [0.0; 3], [1.0; 3]);
        assert!(t.iter().all(|&v| (v * 255.0 - 90.0).abs() < 1e-3));
    }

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

    #[test]
    fn bbox_parsing_rejects_bad_text() {
        assert_eq!(
            BBox::parse("1,2,3,4").unwrap(),
            BBox {
                x: 1.0,
                y: 2.0,
                w: 3.0,
                h: 4.0
            }
        );
        assert!(BBox::parse("1,2,3").is_err());
        assert!(BBox::parse("1,2,0,4").is_err());
        assert!(BBox::parse("a,b,c,d").is_err());
        assert!(BBox::parse("1,2,nan,4").is_err());
    }
}
