//! Shared by the tests and `examples/measure.rs`: the shared cases, leave-one-case-out
//! templates, the generated test set, and the oracle pose (a perfect network).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use incusreg_fit::geometry::Similarity;
use incusreg_fit::surface::Surface;
use incusreg_fit::synthetic::{
    ScanOptions, random_ct_frame, simulate_segmentation, transform_mesh,
};
use incusreg_fit::{Template, mean_shape};
use incusreg_infer::{AtlasMap, UvInverter};
use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, PnpOptions, Pose, pose_errors, solve_pnp};
use incusreg_render::SceneMesh;
use incusreg_render::coordmap::render_coordinate_map;
use nalgebra::{Point2, Point3};

pub const CASES: [&str; 3] = ["5997", "6088", "6742"];
pub const SPACINGS: [f64; 3] = [0.2, 0.3, 0.4];

/// `../shared/data/ossicles`, when present.
pub fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles");
    p.is_dir().then_some(p)
}

pub fn case_mesh(dir: &Path, case: &str) -> Mesh {
    incusreg_mesh::read_mesh(dir.join(format!("cases/{case}/ossicles.obj"))).unwrap()
}

/// The template made from every case but `held_out` (never from the case it fits).
pub fn loo_template(dir: &Path, held_out: &str) -> Template {
    let others: Vec<Mesh> = CASES
        .iter()
        .filter(|c| **c != held_out)
        .map(|c| case_mesh(dir, c))
        .collect();
    Template::from_mesh(
        mean_shape(&others).unwrap(),
        format!("mean of all but {held_out}"),
    )
    .unwrap()
}

/// A seed per (case, spacing, mirror) so every run sees the same test set.
pub fn seed(case: &str, spacing: f64, mirror: bool) -> u64 {
    case.parse::<u64>().unwrap() * 1000 + (spacing * 100.0).round() as u64 * 10 + mirror as u64
}

/// One item of the generated test set: a segmentation in a random CT frame (mirrored on
/// request) and the frame that took the case's own mesh there.
pub struct Generated {
    pub patient: Mesh,
    pub frame: Similarity,
}

pub fn generate(truth: &Mesh, spacing: f64, seed: u64, mirror: bool) -> Generated {
    let seg = simulate_segmentation(truth, &ScanOptions::at(spacing, seed));
    let frame = random_ct_frame(seed, mirror);
    Generated {
        patient: transform_mesh(&seg, &frame),
        frame,
    }
}

/// Mean and 95th percentile of per-vertex distances between two meshes of one vertex order.
pub fn vertex_error(a: &[[f64; 3]], b: &[[f64; 3]]) -> (f64, f64) {
    let mut d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| incusreg_fit::geometry::dist(*p, *q))
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (mean, incusreg_fit::report::percentile(&d, 0.95))
}

/// The baseline the issue measured: the similarity-aligned template, each vertex moved to its
/// closest point on the patient's surface.
pub fn closest_point_baseline(aligned: &Mesh, patient: &Mesh) -> Vec<[f64; 3]> {
    let s = Surface::new(patient);
    aligned
        .vertices
        .iter()
        .map(|&p| s.closest(p).point)
        .collect()
}

/// Mean |Δμ| and |Δν| of the map `fitted` carries, read at the truth's mapped (incus)
/// vertices: each true vertex position is projected onto the fitted surface and the atlas map is
/// interpolated there (barycentric, over the triangle's three mapped corners), then compared with
/// the truth's own (μ, ν) at that vertex. Triangles with an unmapped corner fall back to the
/// nearest mapped corner. `truth` and `fitted` share the atlas vertex order, any common frame.
pub fn map_error(truth: &[[f64; 3]], fitted: &Mesh, map: &AtlasMap) -> (f64, f64) {
    let s = Surface::new(fitted);
    let (mut dm, mut dn, mut n) = (0.0, 0.0, 0usize);
    for v in map.region() {
        let (mu, nu) = map.uv(v as usize).expect("region vertices are mapped");
        let c = s.closest(truth[v as usize]);
        let t = fitted.triangles[c.triangle as usize];
        let corners = t.map(|i| fitted.vertices[i as usize]);
        let w = barycentric(c.point, corners[0], corners[1], corners[2]);
        let uvs = t.map(|i| map.uv(i as usize));
        let read = if uvs.iter().all(Option::is_some) {
            let u = uvs.map(|x| x.expect("checked"));
            (
                w[0] * u[0].0 + w[1] * u[1].0 + w[2] * u[2].0,
                w[0] * u[0].1 + w[1] * u[1].1 + w[2] * u[2].1,
            )
        } else {
            let best = (0..3)
                .filter(|&k| uvs[k].is_some())
                .max_by(|&a, &b| w[a].total_cmp(&w[b]));
            match best {
                Some(k) => uvs[k].expect("filtered"),
                None => continue,
            }
        };
        dm += (read.0 - mu).abs();
        dn += (read.1 - nu).abs();
        n += 1;
    }
    (dm / n as f64, dn / n as f64)
}

/// Barycentric weights of `p` (on or near the triangle) in `a, b, c`.
fn barycentric(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    use incusreg_fit::geometry::{dot, sub};
    let (v0, v1, v2) = (sub(b, a), sub(c, a), sub(p, a));
    let (d00, d01, d11) = (dot(v0, v0), dot(v0, v1), dot(v1, v1));
    let (d20, d21) = (dot(v2, v0), dot(v2, v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-300 {
        return [1.0, 0.0, 0.0];
    }
    let v = (d11 * d20 - d01 * d21) / den;
    let w = (d00 * d21 - d01 * d20) / den;
    [1.0 - v - w, v, w]
}

/// The shared case's camera, true pose, hand mask and the built-in atlas map.
pub struct PoseCase {
    pub k: Intrinsics,
    pub gt: Pose,
    pub mask: image::GrayImage,
    pub map: AtlasMap,
}

pub fn pose_case(dir: &Path, case: &str) -> PoseCase {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/atlas_map.json");
    PoseCase {
        k: Intrinsics::read_json(dir.join("camera.json")).unwrap(),
        gt: Pose::read_text(dir.join(format!("cases/{case}/gt_cam_T_obj.txt"))).unwrap(),
        mask: image::open(dir.join(format!("cases/{case}/hand_mask.png")))
            .unwrap()
            .to_luma8(),
        map: AtlasMap::read(&models).unwrap(),
    }
}

/// The pose with a perfect network: the truth's (μ, ν) rendered at the true pose at the visible
/// incus pixels (the hand mask), inverted on `mesh` (same vertex order, the case's frame), then
/// the project's PnP. Returns (rotation °, lateral mm (|x, y| at the centroid), depth %).
pub fn oracle_pose(truth: &Mesh, mesh: &Mesh, c: &PoseCase) -> (f64, f64, f64) {
    let lat: Vec<f64> = (0..c.map.num_vertices())
        .map(|v| c.map.uv(v).map_or(f64::NAN, |u| u.0))
        .collect();
    let lon: Vec<f64> = (0..c.map.num_vertices())
        .map(|v| c.map.uv(v).map_or(f64::NAN, |u| u.1))
        .collect();
    let cm =
        render_coordinate_map(&[SceneMesh::new(truth, c.gt)], 0, &lat, &lon, &c.k, None).unwrap();
    let inverter = UvInverter::new(&c.map, &mesh.triangles, 0.02).unwrap();
    let (mut obj, mut img) = (Vec::new(), Vec::new());
    let w = cm.roi.width;
    for (i, &inside) in cm.mask.iter().enumerate() {
        let (x, y) = (cm.roi.x + i as u32 % w, cm.roi.y + i as u32 / w);
        if !inside || c.mask.get_pixel(x, y)[0] <= 127 {
            continue;
        }
        if let Some(hit) = inverter.locate(cm.mu[i] as f64, cm.nu[i] as f64) {
            let p = hit.point(&mesh.vertices);
            obj.push(Point3::new(p[0], p[1], p[2]));
            img.push(Point2::new(x as f64 + 0.5, y as f64 + 0.5));
        }
    }
    let sol = solve_pnp(&obj, &img, &c.k, &PnpOptions::default()).unwrap();
    let pts: Vec<Point3<f64>> = truth
        .vertices
        .iter()
        .map(|v| Point3::new(v[0], v[1], v[2]))
        .collect();
    let e = pose_errors(&sol.pose, &c.gt, Some(&pts), None).unwrap();
    (
        e.rotation_deg,
        e.translation_mm[0].hypot(e.translation_mm[1]),
        e.depth_error_pct,
    )
}
