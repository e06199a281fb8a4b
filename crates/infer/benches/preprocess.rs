//! Pre-processing cost per 1920×1080 frame: the locator's area downscale (non-integer factor 7.5 →
//! 256×144, the training default, and the integer factor 10 → 192×108), the ranking of its blobs
//! (by size, and by confidence as the pipeline does) and the contract's 64×64 bilinear crop.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use incusreg_infer::{BBox, Crop, Mask, RgbImage, downscale_area};

fn frame() -> RgbImage {
    RgbImage::from_fn(1920, 1080, |c, r| {
        image::Rgb([(c * 7 + r) as u8, (c ^ r) as u8, (c * r / 13) as u8])
    })
}

fn benches(c: &mut Criterion) {
    let f = frame();
    let (m, s) = ([0.5; 3], [0.25; 3]);
    c.bench_function("downscale_area/1920x1080_to_256x144", |b| {
        b.iter(|| downscale_area(black_box(&f), 256, 144, m, s))
    });
    c.bench_function("downscale_area/1920x1080_to_192x108", |b| {
        b.iter(|| downscale_area(black_box(&f), 192, 108, m, s))
    });
    // A 256×144 probability map with five Gaussian blobs of different sizes and heights.
    let blobs = [
        (40.0, 30.0, 6.0, 0.9),
        (120.0, 70.0, 14.0, 0.7),
        (200.0, 100.0, 9.0, 0.95),
        (60.0, 120.0, 3.0, 0.6),
        (230.0, 20.0, 20.0, 0.65),
    ];
    let p: Vec<f32> = (0..256 * 144)
        .map(|i| {
            let (x, y) = ((i % 256) as f64, (i / 256) as f64);
            blobs
                .iter()
                .map(|&(cx, cy, r, h)| {
                    h * (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * r * r)).exp()
                })
                .fold(0.0, f64::max) as f32
        })
        .collect();
    let mask = Mask::from_probabilities(256, 144, &p, 0.5);
    c.bench_function("locator_blobs/by_size_256x144", |b| {
        b.iter(|| black_box(&mask).components())
    });
    c.bench_function("locator_blobs/by_confidence_256x144", |b| {
        b.iter(|| black_box(&mask).components_by_confidence(black_box(&p)))
    });
    let crop = Crop::from_bbox(&BBox::new(900.0, 500.0, 240.0, 180.0).unwrap(), 1.5, 64);
    let mut out = vec![0f32; 3 * 64 * 64];
    c.bench_function("crop_sample/64x64", |b| {
        b.iter(|| crop.sample(black_box(&f), m, s, &mut out))
    });
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
criterion_group! {
    name = preprocess;
    config = Criterion::default().without_plots();
    targets = benches
}
criterion_main!(preprocess);
