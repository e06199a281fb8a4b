//! Checks against the three real cases in ../shared/data/ossicles (skipped, saying so, when the
//! data is absent): the ossicles rendered at the ground-truth pose contain the hand-drawn incus
//! mask, and their silhouette agrees with the convex hull of the projected vertices.

mod common;

use std::path::Path;

use incusreg_mesh::{Mesh, read_mesh};
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{RenderOptions, SceneMesh, render};

const CASES: [&str; 3] = ["5997", "6088", "6742"];

fn camera() -> Intrinsics {
    Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap()
}

fn load(case: &str, data: &Path) -> (Mesh, Pose) {
    let dir = data.join("cases").join(case);
    (
        read_mesh(dir.join("ossicles.obj")).unwrap(),
        common::gt_pose(data, case),
    )
}

#[test]
fn ossicles_at_gt_pose_contain_the_hand_drawn_incus_mask() {
    let Some(data) = common::data_dir() else {
        return;
    };
    for case in CASES {
        let (mesh, pose) = load(case, &data);
        let r = render(
            &[SceneMesh::new(&mesh, pose)],
            &camera(),
            None,
            RenderOptions::visibility(),
        )
        .unwrap();
        let hand = image::open(data.join("cases").join(case).join("hand_mask.png"))
            .unwrap()
            .to_luma8();
        assert_eq!((hand.width(), hand.height()), (1920, 1080));
        let (mut inside, mut total) = (0usize, 0usize);
        for (i, p) in hand.pixels().enumerate() {
            if p.0[0] > 127 {
                total += 1;
                inside += r.is_covered(i) as usize;
            }
        }
        let frac = inside as f64 / total as f64;
        println!(
            "case {case}: {inside} of {total} hand-mask pixels rendered ({:.4} %)",
            100.0 * frac
        );
        assert!(total > 1000);
        assert!(
            frac >= 0.99,
            "case {case}: only {:.3} % of the hand mask is covered",
            100.0 * frac
        );
    }
}

/// Convex hull (Andrew's monotone chain), counter-clockwise in a y-down frame's math sense.
fn hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a.partial_cmp(b).unwrap());
    p.dedup();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

fn area(h: &[[f64; 2]]) -> f64 {
    (0..h.len())
        .map(|i| {
            let (a, b) = (h[i], h[(i + 1) % h.len()]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

/// Signed distance of `q` outside the convex polygon `h` (≤ 0 inside).
fn outside_distance(h: &[[f64; 2]], q: [f64; 2]) -> f64 {
    (0..h.len())
        .map(|i| {
            let (a, b) = (h[i], h[(i + 1) % h.len()]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            -((dx * (q[1] - a[1]) - dy * (q[0] - a[0])) / (dx * dx + dy * dy).sqrt())
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn silhouette_agrees_with_the_projected_vertex_hull() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let k = camera();
    for case in CASES {
        let (mesh, pose) = load(case, &data);
        let projected: Vec<[f64; 2]> = mesh
            .vertices
            .iter()
            .map(|v| {
                let c = pose.transform(&nalgebra::Point3::new(v[0], v[1], v[2]));
                let uv = k.project(&c.coords).unwrap();
                [uv.x, uv.y]
            })
            .collect();
        // The ossicles leave the frame in case 5997: widen the image (shifting the principal
        // point) so that the whole silhouette is rasterized.
        let (min_u, min_v) = projected
            .iter()
            .fold((f64::INFINITY, f64::INFINITY), |a, p| {
                (a.0.min(p[0]), a.1.min(p[1]))
            });
        let (max_u, max_v) = projected
            .iter()
            .fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |a, p| {
                (a.0.max(p[0]), a.1.max(p[1]))
            });
        let (sx, sy) = (8.0 - min_u.floor(), 8.0 - min_v.floor());
        let (w, h) = ((max_u - min_u) as u32 + 16, (max_v - min_v) as u32 + 16);
        let wide = Intrinsics::new(k.fx, k.fy, k.cx + sx, k.cy + sy, w, h).unwrap();
        let vertex_hull = hull(projected.iter().map(|p| [p[0] + sx, p[1] + sy]).collect());
        let r = render(
            &[SceneMesh::new(&mesh, pose)],
            &wide,
            None,
            RenderOptions::visibility(),
        )
        .unwrap();
        let centres: Vec<[f64; 2]> = (0..r.roi().len())
            .filter(|&i| r.is_covered(i))
            .map(|i| [(i % w as usize) as f64 + 0.5, (i / w as usize) as f64 + 0.5])
            .collect();
        // Every covered pixel centre is inside the hull of the vertices (to rounding) ...
        let worst_out = centres
            .iter()
            .map(|&c| outside_distance(&vertex_hull, c))
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            worst_out <= 1e-9,
            "case {case}: a covered pixel centre is {worst_out} px outside"
        );
        // ... and every hull vertex (an extreme point of the silhouette) has a covered pixel centre
        // within one pixel diagonal, so the silhouette reaches out to the hull everywhere.
        for v in &vertex_hull {
            let near = centres
                .iter()
                .map(|c| ((c[0] - v[0]).powi(2) + (c[1] - v[1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(
                near <= std::f64::consts::SQRT_2,
                "case {case}: hull vertex {v:?} is {near} px from the silhouette"
            );
        }
        let ratio = area(&hull(centres)) / area(&vertex_hull);
        println!("case {case}: area(hull(silhouette)) / area(hull(vertices)) = {ratio:.5}");
        assert!(
            ratio > 0.99 && ratio <= 1.0,
            "case {case}: hull area ratio {ratio}"
        );
    }
}

/// A pixel of background enclosed on all four sides by one mesh's triangles would be a crack
/// between triangles (the shared meshes are closed surfaces, so seen from anywhere they cover a
/// simply filled region around every interior pixel).
#[test]
fn closed_meshes_render_without_cracks() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let k = camera();
    for case in CASES {
        for name in ["ossicles", "facial_nerve", "chorda"] {
            let dir = data.join("cases").join(case);
            let mesh = read_mesh(dir.join(format!("{name}.obj"))).unwrap();
            let pose = common::gt_pose(&data, case);
            let r = render(
                &[SceneMesh::new(&mesh, pose)],
                &k,
                None,
                RenderOptions::visibility(),
            )
            .unwrap();
            let mut cracks = Vec::new();
            for y in 1..1079u32 {
                for x in 1..1919u32 {
                    if r.hit_at(x, y).is_none()
                        && [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]
                            .iter()
                            .all(|&(a, b)| r.hit_at(a, b).is_some())
                    {
                        cracks.push((x, y));
                    }
                }
            }
            assert!(
                cracks.is_empty(),
                "case {case} {name}: enclosed background pixels {:?}",
                &cracks[..cracks.len().min(5)]
            );
        }
    }
}
