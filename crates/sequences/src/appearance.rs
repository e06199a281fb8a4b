//! What happens to a microscope image between the scene and the file: defocus blur, exposure
//! (gain) and sensor noise, applied in that order to a linear RGB buffer of 8-bit levels.

use image::RgbImage;
use rand::Rng;

/// An RGB image as f32 levels (0–255), interleaved.
#[derive(Debug, Clone)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f32>,
}

impl Canvas {
    pub fn from_rgb(img: &RgbImage) -> Canvas {
        Canvas {
            width: img.width(),
            height: img.height(),
            data: img.as_raw().iter().map(|&v| v as f32).collect(),
        }
    }

    /// Rounded and clamped to 8 bits.
    pub fn to_rgb(&self) -> RgbImage {
        let raw = self
            .data
            .iter()
            .map(|&v| (v + 0.5).clamp(0.0, 255.0) as u8)
            .collect();
        RgbImage::from_raw(self.width, self.height, raw).expect("canvas size")
    }

    pub fn gain(&mut self, g: f64) {
        let g = g as f32;
        self.data.iter_mut().for_each(|v| *v *= g);
    }

    /// Separable Gaussian blur of standard deviation `sigma` px (kernel radius 3σ), edges
    /// clamped.
    pub fn blur(&mut self, sigma: f64) {
        if sigma <= 0.0 {
            return;
        }
        let radius = (3.0 * sigma).ceil() as i64;
        let kernel: Vec<f32> = {
            let k: Vec<f64> = (-radius..=radius)
                .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
                .collect();
            let s: f64 = k.iter().sum();
            k.iter().map(|v| (v / s) as f32).collect()
        };
        let (w, h) = (self.width as i64, self.height as i64);
        let mut tmp = vec![0f32; self.data.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0f32; 3];
                for (k, &kv) in kernel.iter().enumerate() {
                    let xx = (x + k as i64 - radius).clamp(0, w - 1);
                    let i = 3 * (y * w + xx) as usize;
                    for (c, a) in acc.iter_mut().enumerate() {
                        *a += kv * self.data[i + c];
                    }
                }
                tmp[3 * (y * w + x) as usize..][..3].copy_from_slice(&acc);
            }
        }
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0f32; 3];
                for (k, &kv) in kernel.iter().enumerate() {
                    let yy = (y + k as i64 - radius).clamp(0, h - 1);
                    let i = 3 * (yy * w + x) as usize;
                    for c in 0..3 {
                        acc[c] += kv * tmp[i + c];
                    }
                }
                self.data[3 * (y * w + x) as usize..][..3].copy_from_slice(&acc);
            }
        }
    }

    /// Add independent Gaussian noise of standard deviation `sigma` levels to every channel
    /// (Box–Muller, so that only the seeded uniform generator is needed).
    pub fn noise(&mut self, sigma: f64, rng: &mut impl Rng) {
        if sigma <= 0.0 {
            return;
        }
        let mut chunks = self.data.chunks_exact_mut(2);
        for pair in &mut chunks {
            let (a, b) = gaussian_pair(rng);
            pair[0] += (sigma * a) as f32;
            pair[1] += (sigma * b) as f32;
        }
        for v in chunks.into_remainder() {
            *v += (sigma * gaussian_pair(rng).0) as f32;
        }
    }
}

fn gaussian_pair(rng: &mut impl Rng) -> (f64, f64) {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]: ln is finite
    let u2: f64 = rng.random::<f64>();
    let r = (-2.0 * u1.ln()).sqrt();
    let th = std::f64::consts::TAU * u2;
    (r * th.cos(), r * th.sin())
}

/// A bump rising from 0 to 1 and back over `[start, end)`: sin²(π (i − start) / (end − start)).
pub fn bump(i: usize, start: usize, end: usize) -> f64 {
    if i < start || i >= end || end <= start {
        return 0.0;
    }
    let s = (i - start) as f64 / (end - start) as f64;
    (std::f64::consts::PI * s).sin().powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn blur_keeps_the_mean_and_spreads_a_point() {
        let mut c = Canvas {
            width: 21,
            height: 21,
            data: vec![0.0; 21 * 21 * 3],
        };
        c.data[3 * (10 * 21 + 10)] = 255.0;
        c.blur(1.5);
        let total: f32 = c.data.iter().step_by(3).sum();
        assert!((total - 255.0).abs() < 0.01, "{total}");
        let centre = c.data[3 * (10 * 21 + 10)];
        let expected = 255.0 / (2.0 * std::f32::consts::PI * 1.5 * 1.5);
        assert!(
            (centre - expected).abs() / expected < 0.05,
            "{centre} vs {expected}"
        );
    }

    #[test]
    fn noise_has_the_asked_spread() {
        let mut c = Canvas {
            width: 100,
            height: 100,
            data: vec![100.0; 30_000],
        };
        c.noise(4.0, &mut rand_pcg::Pcg64::seed_from_u64(1));
        let n = c.data.len() as f64;
        let mean = c.data.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = c
            .data
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!((mean - 100.0).abs() < 0.1 && (var.sqrt() - 4.0).abs() < 0.1);
    }
}
