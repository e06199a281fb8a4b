//! The region term's cost per frame (`incusreg_infer::region`, SRT3D): the procedural ossicles
//! phantom rendered at the demo frame's pose into a 1920×1080 frame at f = 50,000 px (bone over
//! mottled tissue, pixel noise), the histograms learnt there; one refinement with the default
//! settings (7 correspondence iterations at scales 5, 2, 2, 1, 1, 1, 1, 200 lines, one render of
//! the silhouette each) from a start 3° and 0.2 mm off, and one histogram update (what a tracked
//! frame adds); with the contour from the rendered silhouette's pixels and from the mesh's edges
//! (seen through a silhouette at 1/4 of the resolution).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use image::RgbImage;
use incusreg_infer::region::{ContourSource, RegionOptions, RegionTerm};
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{RenderOptions, SceneMesh, render};
use nalgebra::{Rotation3, Unit, Vector3};

fn frame(mesh: &incusreg_mesh::Mesh, k: &Intrinsics, pose: &Pose) -> RgbImage {
    let r = render(
        &[SceneMesh::new(mesh, *pose)],
        k,
        None,
        RenderOptions::visibility(),
    )
    .unwrap();
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut img = RgbImage::new(k.width, k.height);
    for (x, y, p) in img.enumerate_pixels_mut() {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let n = (state % 25) as f64 - 12.0;
        let c = if r.is_covered((y * k.width + x) as usize) {
            [225.0 + n, 205.0 + n, 172.0 + n]
        } else {
            let m = (((x / 16) * 7 + (y / 16) * 13) % 10) as f64 / 10.0;
            [
                150.0 + 40.0 * m + n,
                60.0 + 30.0 * m + n,
                55.0 + 20.0 * m + n,
            ]
        };
        *p = image::Rgb(c.map(|v| v.round().clamp(0.0, 255.0) as u8));
    }
    img
}

fn bench(c: &mut Criterion) {
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let k = Intrinsics::microscope(1920, 1080);
    // The demo frame's pose, as the demo ships it.
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/phantom_demo.json");
    let truth =
        Pose::from_bop_json_str(&std::fs::read_to_string(&path).unwrap(), None, &path).unwrap();
    let img = frame(&mesh, &k, &truth);
    let centroid = mesh
        .vertices
        .iter()
        .map(|v| Vector3::from(*v))
        .sum::<Vector3<f64>>()
        / mesh.vertices.len() as f64;
    let turn = Rotation3::from_axis_angle(
        &Unit::new_normalize(Vector3::new(1.0, 1.0, 0.3)),
        3f64.to_radians(),
    );
    let c_cam = truth.rotation * centroid + truth.translation;
    let start = Pose::new(
        turn * truth.rotation,
        turn * (truth.translation - c_cam) + c_cam + Vector3::new(0.2, -0.1, 0.0),
    );
    let mut g = c.benchmark_group(format!(
        "region (phantom, {} triangles)",
        mesh.triangles.len()
    ));
    g.sample_size(20);
    let sources = [
        ("rendered contour", ContourSource::Rendered),
        (
            "mesh-edge contour, 1/4 visibility",
            ContourSource::MeshEdges {
                visibility_downscale: 4,
            },
        ),
    ];
    for (name, contour) in sources {
        let mut term = RegionTerm::new(RegionOptions {
            contour,
            ..RegionOptions::default()
        })
        .unwrap();
        term.learn(&img, &mesh.vertices, &mesh.triangles, &k, &truth)
            .unwrap();
        g.bench_function(format!("{name}: refine from 3 deg 0.2 mm"), |b| {
            b.iter(|| {
                black_box(
                    term.refine(
                        &img,
                        &mesh.vertices,
                        &mesh.triangles,
                        &k,
                        black_box(&start),
                        &centroid,
                        None,
                    )
                    .unwrap(),
                )
            })
        });
        g.bench_function(format!("{name}: learn the histograms"), |b| {
            b.iter(|| {
                black_box(
                    term.learn(&img, &mesh.vertices, &mesh.triangles, &k, black_box(&truth))
                        .unwrap(),
                )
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
