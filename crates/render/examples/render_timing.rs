//! Median wall time of renders of shared case 5997 (a quick check next to the criterion bench):
//! `cargo run --release -p incusreg-render --example render_timing [ITERATIONS] [VARIANT]`.
//!
//! Without a variant it prints the medians of all of them. With one, it runs ITERATIONS renders
//! of that variant only (for `perf stat -e task-clock` CPU time per render):
//! - `vis`, `all`: a full 1920×1080 render (visibility + depth; all outputs);
//! - `vis_reuse`, `all_reuse`: the same into a reused [`incusreg_render::Render`];
//! - `roi`: the 64×64 incus crop of the criterion bench (K zoomed so the incus patch spans
//!   ~56 px, the authors' (μ, ν) map as attributes), with [`render`];
//! - `roi_posed`: the same crop from a [`PosedScene`] prepared once per pose, into a reused
//!   result;
//! - `roi_batch2`: ITERATIONS crops with [`render`] spread over a 2-thread rayon pool (the
//!   ≥ 10,000 crops / s target of issue 3), printing crops per second;
//! - `roi_posed_batch2`: the same from the [`PosedScene`], a reused result per thread.

#[path = "../tests/common/mod.rs"]
mod common;

use std::cell::RefCell;
use std::time::Instant;

use incusreg_mesh::read_mesh;
use incusreg_pnp::Intrinsics;
use incusreg_render::{
    Attributes, PosedScene, RenderOptions, SceneMesh, render, render_into, render_posed_into,
};
use rayon::prelude::*;

fn main() {
    let n: usize = std::env::args().nth(1).map_or(50, |s| s.parse().unwrap());
    let only = std::env::args().nth(2);
    let Some(data) = common::data_dir() else {
        return;
    };
    let mesh = read_mesh(data.join("cases/5997/ossicles.obj")).unwrap();
    let pose = common::gt_pose(&data, "5997");
    let scene = [SceneMesh::new(&mesh, pose)];
    let full = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    let (zoomed, roi, attrs) = common::incus_crop(&data, &mesh, &pose);
    let mapped = [SceneMesh::new(&mesh, pose).with_attributes(Attributes::f64(&attrs, 2))];
    let crop = || render(&mapped, &zoomed, Some(roi), RenderOptions::default()).unwrap();
    // A mesh's back faces are culled from the second time a thread sees it (`src/facing.rs`):
    // render once first, as any program rendering more than one view does.
    crop();
    let posed = PosedScene::new(&mapped, &zoomed).unwrap();

    let median = |f: &dyn Fn()| {
        let mut t: Vec<f64> = (0..n)
            .map(|_| {
                let t0 = Instant::now();
                f();
                t0.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        t.sort_by(|a, b| a.partial_cmp(b).unwrap());
        t[n / 2]
    };
    if let Some(which) = only {
        let mut t = render(&scene, &full, None, RenderOptions::default()).unwrap();
        let mut v = render(&scene, &full, None, RenderOptions::visibility()).unwrap();
        let mut c = crop();
        let t0 = Instant::now();
        match which.as_str() {
            "roi_batch2" => {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(2)
                    .build()
                    .unwrap();
                pool.install(|| (0..n).into_par_iter().for_each(|_| drop(crop())));
                let s = t0.elapsed().as_secs_f64();
                println!("{n} crops on 2 threads: {:.0} crops/s", n as f64 / s);
                return;
            }
            "roi_posed_batch2" => {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(2)
                    .build()
                    .unwrap();
                pool.install(|| {
                    // At least 32 crops per rayon job: `for_each_init` renders a result for
                    // each job (see the criterion bench).
                    (0..n)
                        .into_par_iter()
                        .with_min_len(32)
                        .for_each_init(crop, |target, _| {
                            render_posed_into(target, &posed, Some(roi), RenderOptions::default())
                                .unwrap()
                        })
                });
                let s = t0.elapsed().as_secs_f64();
                println!("{n} posed crops on 2 threads: {:.0} crops/s", n as f64 / s);
                return;
            }
            "vis" | "all" | "vis_reuse" | "all_reuse" | "roi" | "roi_posed" => {}
            other => panic!("unknown variant {other}"),
        }
        // Batches of 50: the fastest and the median batch's mean (the fastest is the least
        // disturbed by other jobs on a shared machine).
        let mut batches = Vec::new();
        for _ in 0..n.div_ceil(50) {
            let b0 = Instant::now();
            for _ in 0..50 {
                match which.as_str() {
                    "vis" => {
                        drop(render(&scene, &full, None, RenderOptions::visibility()).unwrap())
                    }
                    "all" => drop(render(&scene, &full, None, RenderOptions::default()).unwrap()),
                    "vis_reuse" => {
                        render_into(&mut v, &scene, &full, None, RenderOptions::visibility())
                            .unwrap()
                    }
                    "all_reuse" => {
                        render_into(&mut t, &scene, &full, None, RenderOptions::default()).unwrap()
                    }
                    "roi_posed" => {
                        render_posed_into(&mut c, &posed, Some(roi), RenderOptions::default())
                            .unwrap()
                    }
                    _ => drop(crop()),
                }
            }
            batches.push(b0.elapsed().as_secs_f64() / 50.0 * 1e6);
        }
        let s = t0.elapsed().as_secs_f64();
        batches.sort_by(|a, b| a.partial_cmp(b).unwrap());
        println!(
            "{} × {which}: mean {:.1} µs wall; per batch of 50: fastest {:.1} µs, median {:.1} µs",
            batches.len() * 50,
            s / (batches.len() * 50) as f64 * 1e6,
            batches[0],
            batches[batches.len() / 2]
        );
        return;
    }
    let vis = median(&|| {
        render(&scene, &full, None, RenderOptions::visibility()).unwrap();
    });
    let all = median(&|| {
        render(&scene, &full, None, RenderOptions::default()).unwrap();
    });
    let roi_ms = median(&|| {
        crop();
    });
    let target = RefCell::new(crop());
    let roi_posed = median(&|| {
        render_posed_into(
            &mut target.borrow_mut(),
            &posed,
            Some(roi),
            RenderOptions::default(),
        )
        .unwrap();
    });
    let target = RefCell::new(render(&scene, &full, None, RenderOptions::visibility()).unwrap());
    let vis_reuse = median(&|| {
        render_into(
            &mut target.borrow_mut(),
            &scene,
            &full,
            None,
            RenderOptions::visibility(),
        )
        .unwrap();
    });
    let target = RefCell::new(render(&scene, &full, None, RenderOptions::default()).unwrap());
    let all_reuse = median(&|| {
        render_into(
            &mut target.borrow_mut(),
            &scene,
            &full,
            None,
            RenderOptions::default(),
        )
        .unwrap();
    });
    println!(
        "full visibility {vis:.3} ms (reused buffers {vis_reuse:.3} ms), full all outputs {all:.3} ms \
         (reused {all_reuse:.3} ms); 64x64 incus crop {roi:?} with (mu, nu): {:.1} µs, from a \
         prepared pose {:.1} µs",
        roi_ms * 1e3,
        roi_posed * 1e3
    );
}
