//! Rasterizer speed on the shared case 5997 (ossicles, 2454 vertices / 4908 triangles, at its
//! ground-truth pose): a full 1920×1080 render, and 64×64 crops of the incus patch with the (μ, ν)
//! map as attributes, singly and as a batch over 2 threads (the throughput target is ≥ 10,000
//! crops per second on 2 cores), with `render` and from a `PosedScene` posed once. Skipped, saying
//! so, when the shared data is absent.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use incusreg_mesh::read_mesh;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::coordmap::render_coordinate_map;
use incusreg_render::{
    Attributes, PosedScene, RenderOptions, Roi, SceneMesh, render, render_into, render_posed_into,
};
use rayon::prelude::*;

fn read_pose(path: &Path) -> Pose {
    let text = std::fs::read_to_string(path).unwrap();
    let v: Vec<f64> = text
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .flat_map(|l| l.split_whitespace().map(|x| x.parse::<f64>().unwrap()))
        .collect();
    Pose::from_homogeneous(&nalgebra::Matrix4::from_row_slice(&v)).unwrap()
}

fn benches(c: &mut Criterion) {
    // INCUSREG_DATA overrides the location of the shared data (e.g. on a benchmark machine).
    let data = std::env::var_os("INCUSREG_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles"),
        std::path::PathBuf::from,
    );
    if !data.is_dir() {
        eprintln!(
            "SKIPPED: the shared ossicles data is not present at {}",
            data.display()
        );
        return;
    }
    let dir = data.join("cases/5997");
    let mesh = read_mesh(dir.join("ossicles.obj")).unwrap();
    let pose = read_pose(&dir.join("gt_cam_T_obj.txt"));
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

    // The incus patch of the authors' map (721 vertices, −1 outside → NaN).
    let map: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data.join("coordmap/ossiclesCoordinateMapping_v2.json")).unwrap(),
    )
    .unwrap();
    let values = |key: &str| -> Vec<f64> {
        map[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .map(|v| if v < 0.0 { f64::NAN } else { v })
            .collect()
    };
    let (lat, lon) = (values("latitude"), values("longitude"));
    let attrs: Vec<f64> = lat.iter().zip(&lon).flat_map(|(&a, &b)| [a, b]).collect();

    // Zoom so that the incus patch spans ~56 px, as the 64×64 training crops see it.
    let patch: Vec<[f64; 2]> = (0..mesh.vertices.len())
        .filter(|&i| lat[i].is_finite())
        .map(|i| {
            let v = mesh.vertices[i];
            let p = pose.transform(&nalgebra::Point3::new(v[0], v[1], v[2]));
            full.project(&p.coords).map(|q| [q.x, q.y]).unwrap()
        })
        .collect();
    let (lo, hi) = patch.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    );
    let scale = 56.0 / (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let (w, h) = ((1920.0 * scale) as u32, (1080.0 * scale) as u32);
    let zoomed = Intrinsics::new(
        50_000.0 * scale,
        50_000.0 * scale,
        960.0 * scale,
        540.0 * scale,
        w,
        h,
    )
    .unwrap();
    let centre = [(lo[0] + hi[0]) / 2.0 * scale, (lo[1] + hi[1]) / 2.0 * scale];
    let roi = Roi::new(
        (centre[0] - 32.0).round().clamp(0.0, (w - 64) as f64) as u32,
        (centre[1] - 32.0).round().clamp(0.0, (h - 64) as f64) as u32,
        64,
        64,
    );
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
                (0..BATCH).into_par_iter().for_each_init(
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

criterion_group!(render_benches, benches);
criterion_main!(render_benches);
