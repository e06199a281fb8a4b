//! Criterion benches of EPnP, Levenberg–Marquardt and RANSAC at 100 / 1,000 / 4,096
//! correspondences in the microscope regime (f = 50,000 px, 400–950 mm, 2 px noise; RANSAC with
//! 30 % gross outliers).

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use incusreg_pnp::{LmOptions, PnpOptions, epnp, refine_lm, solve_pnp};
use nalgebra::{Vector2, Vector3};
use std::hint::black_box;

const SIZES: [usize; 3] = [100, 1000, 4096];

fn prepared(n: usize, outliers: f64) -> (common::Scene, Vec<Vector3<f64>>, Vec<Vector2<f64>>) {
    let s = common::microscope_scene(n, 2.0, outliers, 1);
    let c: Vector3<f64> = s.obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
    let obj: Vec<Vector3<f64>> = s.obj.iter().map(|p| p.coords - c).collect();
    let k = s.k;
    let img = s
        .img
        .iter()
        .map(|p| Vector2::new((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy))
        .collect();
    (s, obj, img)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("epnp");
    for n in SIZES {
        let (s, obj, img) = prepared(n, 0.0);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| epnp(black_box(&obj), black_box(&img), s.k.fx, s.k.fy).unwrap())
        });
    }
    g.finish();

    let mut g = c.benchmark_group("lm");
    for n in SIZES {
        let (s, obj, img) = prepared(n, 0.0);
        let start = epnp(&obj, &img, s.k.fx, s.k.fy).unwrap();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                refine_lm(
                    black_box(&obj),
                    black_box(&img),
                    s.k.fx,
                    s.k.fy,
                    &start,
                    &LmOptions::default(),
                )
                .unwrap()
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("solve_pnp_no_ransac");
    for n in SIZES {
        let (s, _, _) = prepared(n, 0.0);
        let o = PnpOptions {
            ransac: false,
            ..PnpOptions::default()
        };
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| solve_pnp(black_box(&s.obj), black_box(&s.img), &s.k, &o).unwrap())
        });
    }
    g.finish();

    let mut g = c.benchmark_group("ransac_30pct_outliers");
    for n in SIZES {
        let (s, _, _) = prepared(n, 0.3);
        let o = PnpOptions::default();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| solve_pnp(black_box(&s.obj), black_box(&s.img), &s.k, &o).unwrap())
        });
    }
    g.finish();
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
