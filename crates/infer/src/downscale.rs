//! The locator's input: the whole frame downscaled by area averaging, normalised.

use image::RgbImage;
use rayon::prelude::*;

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

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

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
}
