//! Render-and-compare cost per frame on the synthetic fixture of `tests/refine.rs` (case 5997's
//! mesh, v2 incus patch, facial nerve and chorda as occluders, at its ground-truth pose; the
//! phantom without the shared data): one score (one 64 × 64 render), one refinement from a
//! 15° / 2 mm start, and the whole selection (hypotheses + scoring + refinement) in both modes.

#[path = "../tests/refine_common/mod.rs"]
mod refine_common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use incusreg_infer::UvInverter;
use incusreg_infer::hypotheses::CorrespondenceView;
use incusreg_infer::refine::{
    Mode, RefineInputs, RefineOptions, SelectOptions, refine_pose, select_and_refine,
};
use incusreg_infer::score::{Observation, ScoreOptions, Scorer};
use nalgebra::{Point2, Point3, Vector3};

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
        let mut sc = Scorer::new(
            &fx.scene,
            &obs,
            &fx.camera,
            &fx.crop,
            None,
            ScoreOptions::default(),
        )
        .unwrap();
        b.iter(|| black_box(sc.score(black_box(&fx.truth)).unwrap()))
    });
    let bare =
        incusreg_infer::score::MappedScene::new(&fx.mesh.vertices, &fx.mesh.triangles, &fx.map)
            .unwrap();
    g.bench_function("score one pose, no occluders", |b| {
        let mut sc = Scorer::new(
            &bare,
            &obs,
            &fx.camera,
            &fx.crop,
            None,
            ScoreOptions::default(),
        )
        .unwrap();
        b.iter(|| black_box(sc.score(black_box(&fx.truth)).unwrap()))
    });
    g.bench_function("refine from 15 deg 2 mm", |b| {
        let mut sc = Scorer::new(
            &fx.scene,
            &obs,
            &fx.camera,
            &fx.crop,
            None,
            ScoreOptions::default(),
        )
        .unwrap();
        b.iter(|| {
            black_box(refine_pose(&mut sc, black_box(&start), &RefineOptions::default()).unwrap())
        })
    });
    // Correspondences of the perfect output, as the pipeline would hand them over.
    let inv = UvInverter::new(&fx.map, &fx.mesh.triangles, 0.01).unwrap();
    let (mut img, mut obj, mut pix) = (Vec::new(), Vec::new(), Vec::new());
    let plane = 64 * 64;
    for p in 0..plane {
        if fx.output[p] > 0.5
            && let Some(h) =
                inv.locate(fx.output[plane + p] as f64, fx.output[2 * plane + p] as f64)
        {
            let q = h.point(&fx.mesh.vertices);
            let (x, y) = fx.crop.pixel_to_frame((p % 64) as f64, (p / 64) as f64);
            img.push(Point2::new(x, y));
            obj.push(Point3::new(q[0], q[1], q[2]));
            pix.push(p as u32);
        }
    }
    let prior = refine_common::test_prior(&fx);
    for mode in [Mode::Fast, Mode::Thorough] {
        let opts = SelectOptions {
            mode,
            ..Default::default()
        };
        g.bench_function(format!("select_and_refine {mode:?}"), |b| {
            b.iter(|| {
                black_box(
                    select_and_refine(&RefineInputs {
                        scene: &fx.scene,
                        crop: &fx.crop,
                        network_output: &fx.output,
                        allowed: None,
                        camera: &fx.camera,
                        correspondences: Some(CorrespondenceView {
                            image: &img,
                            object: &obj,
                            pixel: &pix,
                        }),
                        candidates: &[start],
                        prior: Some(&prior),
                        recess: None,
                        options: &opts,
                    })
                    .unwrap(),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
