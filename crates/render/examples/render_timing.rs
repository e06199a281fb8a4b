//! Median wall time of renders of shared case 5997 (a quick check next to the criterion bench):
//! `cargo run --release -p incusreg-render --example render_timing [ITERATIONS]`.

use std::path::Path;
use std::time::Instant;

use incusreg_mesh::read_mesh;
use incusreg_pnp::{Intrinsics, Pose};
use std::cell::RefCell;

use incusreg_render::{RenderOptions, Roi, SceneMesh, render, render_into};

fn main() {
    let n: usize = std::env::args().nth(1).map_or(50, |s| s.parse().unwrap());
    // An optional second argument runs one variant only (for `perf stat` CPU-time counts).
    let only = std::env::args().nth(2);
    // INCUSREG_DATA overrides the location of the shared data (e.g. on a benchmark machine).
    let data = std::env::var_os("INCUSREG_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles"),
        std::path::PathBuf::from,
    );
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
    let s = 0.0342;
    let zoom = Intrinsics::new(50_000.0 * s, 50_000.0 * s, 960.0 * s, 540.0 * s, 65, 36).unwrap();
    let _ = zoom;
    let small = Intrinsics::new(50_000.0 * s, 50_000.0 * s, 960.0 * s, 540.0 * s, 171, 96).unwrap();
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
        for _ in 0..n {
            match which.as_str() {
                "vis" => drop(render(&scene, &full, None, RenderOptions::visibility()).unwrap()),
                "all" => drop(render(&scene, &full, None, RenderOptions::default()).unwrap()),
                "vis_reuse" => {
                    render_into(&mut v, &scene, &full, None, RenderOptions::visibility()).unwrap()
                }
                "all_reuse" => {
                    render_into(&mut t, &scene, &full, None, RenderOptions::default()).unwrap()
                }
                _ => drop(
                    render(
                        &scene,
                        &small,
                        Some(Roi::new(0, 0, 64, 64)),
                        RenderOptions::default(),
                    )
                    .unwrap(),
                ),
            }
        }
        return;
    }
    let vis = median(&|| {
        render(&scene, &full, None, RenderOptions::visibility()).unwrap();
    });
    let all = median(&|| {
        render(&scene, &full, None, RenderOptions::default()).unwrap();
    });
    let roi = median(&|| {
        render(
            &scene,
            &small,
            Some(Roi::new(0, 0, 64, 64)),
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
         (reused {all_reuse:.3} ms), 64x64 roi {:.1} µs",
        roi * 1e3
    );
}
