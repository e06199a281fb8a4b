//! The zoomed square crop of the model contract and its exact inverse mapping.
//!
//! Coordinates are continuous frame pixels: pixel (column c, row r) covers `[c, c+1) × [r, r+1)`
//! and its centre is `(c + 0.5, r + 0.5)` (DEVELOPERS.md). Both the training code and this
//! crate implement exactly the geometry of docs/model_contract.md, so that a crop pixel's
//! (μ, ν) is attached to the frame position the network saw.

use image::RgbImage;

use crate::BBox;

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
}
