//! Rasterizer speed on the shared case 5997 (ossicles, 2454 vertices / 4908 triangles, at its
//! ground-truth pose): a full 1920×1080 render, and 64×64 crops of the incus patch with the (μ, ν)
//! map as attributes, singly and as a batch over 2 threads (the throughput target is ≥ 10,000
//! crops per second on 2 cores), with `render` and from a `PosedScene` posed once. Skipped, saying
//! so, when the shared data is absent.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use incusreg_mesh::read_mesh;
use incusreg_pnp::Intrinsics;
use incusreg_render::coordmap::render_coordinate_map;
use incusreg_render::{
    Attributes, PosedScene, RenderOptions, SceneMesh, render, render_into, render_posed_into,
};
use rayon::prelude::*;

fn benches(c: &mut Criterion) {
    let Some(data) = common::data_dir() else {
        return;
    };
    let mesh = read_mesh(data.join("cases/5997/ossicles.obj")).unwrap();
    let pose = common::gt_pose(&data, "5997");
    let full = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    let scene = [SceneMesh::new(&mesh, pose)];

    let mut g = c.benchmark_group("full_1920x1080");
    g.bench_function("visibility_depth", |b| {
        b.iter(|| render(black_box(&scene), &full, None, RenderOptions::visibility()).unwrap())
    });
    g.bench_function("all_outputs", |b| {
        b.iter(|| render(black_box(&scene), &full, None, RenderOptions::default()).unwrap())
    });
    // Re-rendering into the same buffers (the AR video loop): only the last footprint is cleared.
    let mut target = render(&scene, &full, None, RenderOptions::visibility()).unwrap();
    g.bench_function("visibility_depth_reused", |b| {
        b.iter(|| {
            render_into(
                &mut target,
                black_box(&scene),
                &full,
                None,
                RenderOptions::visibility(),
            )
            .unwrap()
        })
    });
    let mut target = render(&scene, &full, None, RenderOptions::default()).unwrap();
    g.bench_function("all_outputs_reused", |b| {
        b.iter(|| {
            render_into(
                &mut target,
                black_box(&scene),
                &full,
                None,
                RenderOptions::default(),
            )
            .unwrap()
        })
    });
    g.finish();

    // The incus patch of the authors' map (721 vertices), zoomed to ~56 px as the 64×64 training
    // crops see it.
    let (zoomed, roi, attrs) = common::incus_crop(&data, &mesh, &pose);
    let (w, h) = (zoomed.width, zoomed.height);
    let (lat, lon): (Vec<f64>, Vec<f64>) = attrs.chunks(2).map(|c| (c[0], c[1])).unzip();
    let mapped = [SceneMesh::new(&mesh, pose).with_attributes(Attributes::f64(&attrs, 2))];
    let covered = render(&mapped, &zoomed, Some(roi), RenderOptions::default())
        .unwrap()
        .covered();
    eprintln!("incus crop: image {w}×{h}, {roi:?}, {covered} covered pixels");

    let mut g = c.benchmark_group("roi_64x64_incus");
    g.throughput(Throughput::Elements(1));
    g.bench_function("render_attributes", |b| {
        b.iter(|| {
            render(
                black_box(&mapped),
                &zoomed,
                Some(roi),
                RenderOptions::default(),
            )
            .unwrap()
        })
    });
    // The same crop from a scene posed once (the synthesis case: many crops of one pose), into a
    // reused result: no vertex transform, input check or allocation per crop.
    // Posed after the renders above: a mesh's back faces are culled from the second time a
    // thread sees it (`src/facing.rs`).
    let posed = PosedScene::new(&mapped, &zoomed).unwrap();
    let mut reused = render(&mapped, &zoomed, Some(roi), RenderOptions::default()).unwrap();
    g.bench_function("posed_render_into", |b| {
        b.iter(|| {
            render_posed_into(
                &mut reused,
                black_box(&posed),
                Some(roi),
                RenderOptions::default(),
            )
            .unwrap()
        })
    });
    g.bench_function("coordinate_map", |b| {
        b.iter(|| {
            render_coordinate_map(black_box(&scene), 0, &lat, &lon, &zoomed, Some(roi)).unwrap()
        })
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    const BATCH: u64 = 256;
    g.throughput(Throughput::Elements(BATCH));
    g.bench_function("batch_256_on_2_threads", |b| {
        b.iter(|| {
            pool.install(|| {
                (0..BATCH).into_par_iter().for_each(|_| {
                    black_box(
                        render(&mapped, &zoomed, Some(roi), RenderOptions::default()).unwrap(),
                    );
                })
            })
        })
    });
    g.bench_function("batch_256_on_2_threads_posed", |b| {
        b.iter(|| {
            pool.install(|| {
                // `for_each_init` makes a result (one render) per rayon job, and without a
                // minimum length rayon splits the batch into up to one job per crop when the
                // threads steal work: runs of at least 32 crops keep that to a few renders.
                (0..BATCH as usize)
                    .into_par_iter()
                    .with_min_len(32)
                    .for_each_init(
                        || render(&mapped, &zoomed, Some(roi), RenderOptions::default()).unwrap(),
                        |target, _| {
                            render_posed_into(target, &posed, Some(roi), RenderOptions::default())
                                .unwrap();
                            black_box(&*target);
                        },
                    )
            })
        })
    });
    g.finish();
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
criterion_group! {
    name = render_benches;
    config = Criterion::default().without_plots();
    targets = benches
}
criterion_main!(render_benches);
