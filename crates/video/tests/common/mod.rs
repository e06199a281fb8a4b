//! Synthetic frames for the tests: smooth moving gradients and a moving bright disc, so that
//! motion compensation has something to do and the PSNR of a codec is meaningful.

#![allow(dead_code)]

use image::{Rgb, RgbImage};

pub fn pattern(i: usize, w: u32, h: u32) -> RgbImage {
    let t = i as f64;
    let (cx, cy) = (
        w as f64 * (0.3 + 0.4 * (t * 0.05).sin().abs()),
        h as f64 * (0.3 + 0.4 * (t * 0.031).cos().abs()),
    );
    let r = h as f64 * 0.15;
    RgbImage::from_fn(w, h, |x, y| {
        let (xf, yf) = (x as f64, y as f64);
        let base = [
            128.0 + 90.0 * ((xf + 2.0 * t) / 37.0).sin(),
            128.0 + 90.0 * ((yf - 1.5 * t) / 29.0).cos(),
            128.0 + 60.0 * ((xf + yf + t) / 53.0).sin(),
        ];
        let d = ((xf - cx).powi(2) + (yf - cy).powi(2)).sqrt();
        let a = (r - d).clamp(0.0, 1.0);
        Rgb(base.map(|v| (v * (1.0 - a) + 240.0 * a).round().clamp(0.0, 255.0) as u8))
    })
}

/// PSNR over all channels, dB.
pub fn psnr(a: &RgbImage, b: &RgbImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let mse = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&p, &q)| (p as f64 - q as f64).powi(2))
        .sum::<f64>()
        / a.as_raw().len() as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}
