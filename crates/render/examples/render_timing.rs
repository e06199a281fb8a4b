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

use std::cell::RefCell;
use std::path::Path;
use std::time::Instant;

use incusreg_mesh::{Mesh, read_mesh};
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{
    Attributes, PosedScene, RenderOptions, Roi, SceneMesh, render, render_into, render_posed_into,
};
use rayon::prelude::*;

/// The incus crop of the criterion bench: the zoomed camera, the 64×64 window and the (μ, ν)
/// attributes (NaN off the incus patch).
fn incus_crop(data: &Path, mesh: &Mesh, pose: &Pose) -> (Intrinsics, Roi, Vec<f64>) {
    let text =
        std::fs::read_to_string(data.join("coordmap/ossiclesCoordinateMapping_v2.json")).unwrap();
    let map: serde_json::Value = serde_json::from_str(&text).unwrap();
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
    let full = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (i, v) in mesh.vertices.iter().enumerate() {
        if lat[i].is_finite() {
            let p = pose.transform(&nalgebra::Point3::new(v[0], v[1], v[2]));
            let q = full.project(&p.coords).unwrap();
            lo = [lo[0].min(q.x), lo[1].min(q.y)];
            hi = [hi[0].max(q.x), hi[1].max(q.y)];
        }
    }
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
    (zoomed, roi, attrs)
}

fn main() {
    let n: usize = std::env::args().nth(1).map_or(50, |s| s.parse().unwrap());
    let only = std::env::args().nth(2);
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
    let text = std::fs::read_to_string(dir.join("gt_cam_T_obj.txt")).unwrap();
    let v: Vec<f64> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .flat_map(|l| l.split_whitespace().map(|x| x.parse::<f64>().unwrap()))
        .collect();
    let pose = Pose::from_homogeneous(&nalgebra::Matrix4::from_row_slice(&v)).unwrap();
    let scene = [SceneMesh::new(&mesh, pose)];
    let full = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    let (zoomed, roi, attrs) = incus_crop(&data, &mesh, &pose);
    let mapped = [SceneMesh::new(&mesh, pose).with_attributes(Attributes::f64(&attrs, 2))];
    let crop = || render(&mapped, &zoomed, Some(roi), RenderOptions::default()).unwrap();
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
                    (0..n).into_par_iter().for_each_init(crop, |target, _| {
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
