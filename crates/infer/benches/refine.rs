//! Render-and-compare cost per frame on the synthetic fixture of `tests/refine.rs` (case 5997's
//! mesh, v2 incus patch, facial nerve and chorda as occluders, at its ground-truth pose; the
//! phantom without the shared data): one score (one 64 × 64 render), one refinement from a
//! 15° / 2 mm start, and the whole selection (hypotheses + scoring + refinement) in both modes.

#[path = "../tests/refine_common/mod.rs"]
mod refine_common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use incusreg_infer::refine::{RefineOptions, refine_pose};
use incusreg_infer::score::Observation;
use incusreg_infer::select::{Mode, SelectOptions};
use nalgebra::Vector3;

fn bench(c: &mut Criterion) {
    let fx = refine_common::fixture();
    let obs = Observation::from_network_output(&fx.output, 64, 0.5, None).unwrap();
    let centroid = fx.scene.region_centroid();
    let start = refine_common::perturb(
        &fx.truth,
        &centroid,
        Vector3::new(1.0, -1.0, 0.5),
        15.0,
        Vector3::new(1.2, 1.2, 1.0).normalize() * 2.0,
    );
    let mut g = c.benchmark_group(format!("refine ({})", fx.name));
    g.sample_size(20);
    g.bench_function("score one pose", |b| {
        let mut sc = refine_common::scorer(&fx, &fx.scene, &obs);
        b.iter(|| black_box(sc.score(black_box(&fx.truth)).unwrap()))
    });
    let bare =
        incusreg_infer::score::MappedScene::new(&fx.mesh.vertices, &fx.mesh.triangles, &fx.map)
            .unwrap();
    g.bench_function("score one pose, no occluders", |b| {
        let mut sc = refine_common::scorer(&fx, &bare, &obs);
        b.iter(|| black_box(sc.score(black_box(&fx.truth)).unwrap()))
    });
    g.bench_function("refine from 15 deg 2 mm", |b| {
        let mut sc = refine_common::scorer(&fx, &fx.scene, &obs);
        b.iter(|| {
            black_box(refine_pose(&mut sc, black_box(&start), &RefineOptions::default()).unwrap())
        })
    });
    let corr = refine_common::correspondences(&fx);
    let prior = refine_common::test_prior(&fx);
    for mode in [Mode::Fast, Mode::Thorough] {
        let opts = SelectOptions {
            mode,
            ..Default::default()
        };
        g.bench_function(format!("select_and_refine {mode:?}"), |b| {
            b.iter(|| {
                black_box(refine_common::select_on_fixture(
                    &fx,
                    &corr,
                    &[start],
                    Some(&prior),
                    &opts,
                ))
            })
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
