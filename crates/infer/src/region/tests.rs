//! The region term alone on rendered frames with exact truth: the procedural ossicles phantom at
//! the demo frame's pose (f = 50,000 px, 1920×1080), shaded bone over mottled tissue with pixel
//! noise; the histograms learnt at the true pose, the refinement started a few degrees and
//! tenths of a millimetre off.

use image::RgbImage;
use incusreg_pnp::metrics::rotation_error_deg;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{RenderOptions, SceneMesh, render};
use nalgebra::{Matrix6, Unit, Vector3, Vector6};

use super::*;

/// The demo frame's pose, as the demo ships it (`models/phantom_demo.json`).
pub(crate) fn phantom_pose() -> Pose {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/phantom_demo.json");
    let text = std::fs::read_to_string(&path).unwrap();
    Pose::from_bop_json_str(&text, None, &path).unwrap()
}

/// A deterministic hash noise in [0, 1).
fn hash(x: u32, y: u32, seed: u32) -> f64 {
    let mut h =
        x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77) ^ seed.wrapping_mul(0xC2B2_AE3D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^= h >> 15;
    h as f64 / 4_294_967_296.0
}

/// The mesh rendered at `pose`: bone (shaded by depth across the object, ± 12 levels of noise)
/// over tissue (red, mottled at 16 px, ± 12 levels of noise).
pub(crate) fn rendered_frame(
    mesh: &incusreg_mesh::Mesh,
    k: &Intrinsics,
    pose: &Pose,
    seed: u32,
) -> RgbImage {
    let r = render(
        &[SceneMesh::new(mesh, *pose)],
        k,
        None,
        RenderOptions::visibility(),
    )
    .unwrap();
    let depth = r.depth();
    let covered: Vec<f32> = (0..depth.len())
        .filter(|&i| r.is_covered(i))
        .map(|i| depth[i])
        .collect();
    let (zmin, zmax) = covered
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &z| (a.min(z), b.max(z)));
    let mut img = RgbImage::new(k.width, k.height);
    for (x, y, p) in img.enumerate_pixels_mut() {
        let i = (y * k.width + x) as usize;
        let n = 24.0 * (hash(x, y, seed) - 0.5);
        let c = if r.is_covered(i) {
            let shade = 1.0 - 0.25 * ((depth[i] - zmin) / (zmax - zmin).max(1e-6)) as f64;
            [232.0 * shade + n, 214.0 * shade + n, 180.0 * shade + n]
        } else {
            let m = hash(x / 16, y / 16, seed + 1);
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

pub(crate) fn centroid(mesh: &incusreg_mesh::Mesh) -> Vector3<f64> {
    mesh.vertices
        .iter()
        .map(|v| Vector3::from(*v))
        .sum::<Vector3<f64>>()
        / mesh.vertices.len() as f64
}

/// The pose turned by `deg` about `axis` (camera frame) through the centroid and shifted by
/// `shift` mm.
pub(crate) fn perturbed(
    pose: &Pose,
    c: &Vector3<f64>,
    axis: Vector3<f64>,
    deg: f64,
    shift: Vector3<f64>,
) -> Pose {
    let w = Unit::new_normalize(axis).into_inner() * deg.to_radians();
    apply(
        pose,
        c,
        &Vector6::new(w.x, w.y, w.z, shift.x, shift.y, shift.z),
    )
    .unwrap()
}

/// What the refinement returns from `start` on the frame learnt at `truth`: rotation error (°),
/// the centroid's error (mm, camera axes), lines.
fn refine_from(
    term: &mut RegionTerm,
    frame: &RgbImage,
    mesh: &incusreg_mesh::Mesh,
    k: &Intrinsics,
    truth: &Pose,
    start: &Pose,
) -> (f64, Vector3<f64>, usize) {
    let c = centroid(mesh);
    let r = term
        .refine(frame, &mesh.vertices, &mesh.triangles, k, start, &c, None)
        .unwrap();
    let rot = rotation_error_deg(&r.pose.rotation, &truth.rotation);
    let dc = r.pose.transform(&c.into()) - truth.transform(&c.into());
    (rot, dc, r.lines)
}

/// Rotations of 3–5° (in the image plane and out of it) with lateral shifts of 0.15–0.3 mm
/// (8–17 px) return to within 0.3° and 0.01 mm (0.6 px); the depth, which moves the contour by
/// 0.25 px a millimetre here, is held, not found: a start 3 mm too far keeps its depth (the
/// network's anchor gives it in the tracker) and still finds its rotation within 0.5°.
#[test]
fn the_region_term_alone_brings_a_perturbed_pose_back_to_the_truth() {
    brings_a_perturbed_pose_back(RegionOptions::default());
}

/// The same with the tracker's contour: the mesh's edges, seen through a silhouette at 1/4 of
/// the frame's resolution.
#[test]
fn the_mesh_edge_contour_brings_a_perturbed_pose_back_to_the_truth() {
    brings_a_perturbed_pose_back(RegionOptions {
        contour: ContourSource::MeshEdges {
            visibility_downscale: 4,
        },
        ..RegionOptions::default()
    });
}

/// The same with the contour found once, at the start, and carried through the scales (the
/// tracker's, whose starts are a frame's motion away).
#[test]
fn the_contour_found_once_brings_a_perturbed_pose_back_to_the_truth() {
    brings_a_perturbed_pose_back(RegionOptions {
        contour: ContourSource::MeshEdges {
            visibility_downscale: 4,
        },
        contour_per_scale: false,
        ..RegionOptions::default()
    });
}

/// A refinement run in parts (the tracker's first iterations without the network's pose, the
/// rest with it) is the one run in a go: `refine` and `refine_joint` are `start` and `iterate`,
/// to the last bit; the histograms learnt from the run's last contour carried to its pose are
/// those learnt from the contour found anew there, within the carried points' drift.
#[test]
fn a_refinement_in_parts_is_the_refinement_in_one_go() {
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let k = Intrinsics::microscope(1920, 1080);
    let truth = phantom_pose();
    let frame = rendered_frame(&mesh, &k, &truth, 5);
    let c = centroid(&mesh);
    let options = RegionOptions {
        contour: ContourSource::MeshEdges {
            visibility_downscale: 4,
        },
        ..RegionOptions::default()
    };
    let mut term = RegionTerm::new(options).unwrap();
    assert!(
        term.learn(&frame, &mesh.vertices, &mesh.triangles, &k, &truth)
            .unwrap()
    );
    let start = perturbed(
        &truth,
        &c,
        Vector3::new(1.0, 1.0, 0.3),
        3.0,
        Vector3::new(0.1, -0.1, 0.0),
    );
    let (v, t) = (&mesh.vertices, &mesh.triangles);
    let whole = term.refine(&frame, v, t, &k, &start, &c, None).unwrap();
    let mut run = term.start(&frame, &k, &start).unwrap();
    for until in [2, 2, 5, 7, 9] {
        term.iterate(&mut run, &frame, v, t, &k, &c, until, None)
            .unwrap();
    }
    assert_eq!(*run.refined(), whole);

    let anchor_pose = perturbed(&truth, &c, Vector3::x(), 1.0, Vector3::new(0.02, 0.0, 0.3));
    let covariance = Matrix6::from_diagonal(&Vector6::new(1e-4, 1e-4, 1e-4, 0.01, 0.01, 0.04));
    let joint = JointOptions::default();
    let one_go = refine_joint(
        &mut term,
        &frame,
        v,
        t,
        &k,
        &start,
        &anchor_pose,
        &covariance,
        &c,
        &joint,
    )
    .unwrap()
    .unwrap();
    let join = |term: &mut RegionTerm, run: &mut RegionRun| {
        join_network(
            term,
            run,
            &frame,
            v,
            t,
            &k,
            &anchor_pose,
            &covariance,
            &c,
            &joint,
        )
        .unwrap()
        .unwrap()
    };
    let mut run = term.start(&frame, &k, &start).unwrap();
    assert_eq!(join(&mut term, &mut run), one_go);
    // Six iterations alone, then the anchor: a different path, the same truth.
    let mut run = term.start(&frame, &k, &start).unwrap();
    term.iterate(&mut run, &frame, v, t, &k, &c, 6, None)
        .unwrap();
    let late = join(&mut term, &mut run);
    assert!(rotation_error_deg(&late.refined.pose.rotation, &truth.rotation) < 0.3);

    let mut carried = term.clone();
    let mut anew = term.clone();
    let pose = run.refined().pose;
    assert!(carried.learn_from_run(&frame, &run, &k, &pose).unwrap());
    assert!(anew.learn(&frame, v, t, &k, &pose).unwrap());
    let (a, b) = (carried.histograms(), anew.histograms());
    let mut worst = 0.0f64;
    for rgb in [
        [232u8, 214, 180],
        [200, 185, 155],
        [170, 70, 60],
        [185, 85, 70],
    ] {
        worst = worst.max((a.foreground_posterior(rgb) - b.foreground_posterior(rgb)).abs());
    }
    assert!(worst < 0.05, "posteriors differ by {worst:.3}");
}

fn brings_a_perturbed_pose_back(options: RegionOptions) {
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let k = Intrinsics::microscope(1920, 1080);
    let truth = phantom_pose();
    let frame = rendered_frame(&mesh, &k, &truth, 7);
    let c = centroid(&mesh);
    let mut term = RegionTerm::new(options).unwrap();
    assert!(
        term.learn(&frame, &mesh.vertices, &mesh.triangles, &k, &truth)
            .unwrap()
    );
    let starts = [
        (Vector3::z(), 0.0, Vector3::zeros()),
        (Vector3::z(), 4.0, Vector3::new(0.2, -0.15, 0.0)),
        (
            Vector3::new(1.0, 1.0, 0.3),
            3.0,
            Vector3::new(-0.1, 0.2, 0.0),
        ),
        (
            Vector3::new(-1.0, 0.4, 0.0),
            3.0,
            Vector3::new(0.1, 0.1, 0.0),
        ),
        (Vector3::y(), 5.0, Vector3::new(0.3, 0.0, 0.0)),
    ];
    for (axis, deg, shift) in starts {
        let start = perturbed(&truth, &c, axis, deg, shift);
        let (rot, dc, lines) = refine_from(&mut term, &frame, &mesh, &k, &truth, &start);
        eprintln!(
            "start {deg}° about {axis:?}, shift {shift:?}: {rot:.3}°, centroid off by {:.4} / {:.4} / {:.3} mm, {lines} lines",
            dc.x, dc.y, dc.z
        );
        assert!(lines >= 150, "{lines} lines");
        assert!(
            rot < 0.3,
            "rotation {rot:.3}° from the truth (start {deg}° about {axis:?})"
        );
        assert!(dc.xy().norm() < 0.01, "lateral {:.4} mm", dc.xy().norm());
        assert!(dc.z.abs() < 0.05, "depth {:.3} mm", dc.z);
    }
    let start = perturbed(
        &truth,
        &c,
        Vector3::new(1.0, 1.0, 0.3),
        3.0,
        Vector3::new(-0.1, 0.2, 3.0),
    );
    let (rot, dc, _) = refine_from(&mut term, &frame, &mesh, &k, &truth, &start);
    eprintln!(
        "3° and 3 mm too far: {rot:.3}°, centroid off by {:.4} / {:.4} / {:.3} mm",
        dc.x, dc.y, dc.z
    );
    assert!(rot < 0.5 && dc.xy().norm() < 0.02 && (dc.z - 3.0).abs() < 0.2);
}

/// Errors: refining before learning, a frame of another size; nothing to see is not an error
/// (the start comes back with no lines).
#[test]
fn bad_input_is_an_error_and_an_unseen_mesh_leaves_the_pose() {
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let k = Intrinsics::microscope(1920, 1080);
    let truth = phantom_pose();
    let frame = rendered_frame(&mesh, &k, &truth, 3);
    let c = centroid(&mesh);
    let mut term = RegionTerm::new(RegionOptions::default()).unwrap();
    assert!(
        term.refine(
            &frame,
            &mesh.vertices,
            &mesh.triangles,
            &k,
            &truth,
            &c,
            None
        )
        .is_err()
    );
    assert!(
        term.learn(&frame, &mesh.vertices, &mesh.triangles, &k, &truth)
            .unwrap()
    );
    let small = RgbImage::new(640, 480);
    assert!(
        term.refine(
            &small,
            &mesh.vertices,
            &mesh.triangles,
            &k,
            &truth,
            &c,
            None
        )
        .is_err()
    );
    let away = Pose::new(
        truth.rotation,
        truth.translation + Vector3::new(500.0, 0.0, 0.0),
    );
    let r = term
        .refine(&frame, &mesh.vertices, &mesh.triangles, &k, &away, &c, None)
        .unwrap();
    assert_eq!((r.lines, r.pose), (0, away));
    assert!(
        RegionTerm::new(RegionOptions {
            histogram_bins: 20,
            ..RegionOptions::default()
        })
        .is_err()
    );
    assert!(
        RegionTerm::new(RegionOptions {
            step_amplitude: 0.5,
            ..RegionOptions::default()
        })
        .is_err()
    );
}

/// The mesh-edge contour's points lie on the silhouette of a render at the frame's own
/// resolution (covered half a pixel and more inside, not outside), their normals point out of
/// it, and they spread over the whole outline: as many as asked, from every side.
#[test]
fn mesh_edge_contour_points_lie_on_the_rendered_silhouette() {
    let mesh = incusreg_mesh::shapes::ossicles_phantom();
    let k = Intrinsics::microscope(1920, 1080);
    let pose = phantom_pose();
    let full = render(
        &[SceneMesh::new(&mesh, pose)],
        &k,
        None,
        RenderOptions::visibility(),
    )
    .unwrap();
    let covered = |u: [f64; 2]| {
        let (x, y) = (u[0].floor() as i64, u[1].floor() as i64);
        x >= 0
            && y >= 0
            && (x as u32) < k.width
            && (y as u32) < k.height
            && full.is_covered((y as u32 * k.width + x as u32) as usize)
    };
    let mut renderer = SilhouetteRenderer::new();
    let points = renderer
        .contour_from_edges(&mesh.vertices, &mesh.triangles, &k, &pose, 200, 4)
        .unwrap();
    assert!(points.len() >= 180, "{} points", points.len());
    let mut on_edge = 0;
    for p in &points {
        let at = |r: f64| [p.centre[0] + p.normal[0] * r, p.centre[1] + p.normal[1] * r];
        if covered(at(-1.5)) && !covered(at(1.5)) {
            on_edge += 1;
        }
        assert_eq!(p.pixel_px, 0.0);
        let y = pose.rotation * p.object + pose.translation;
        let u = k.project(&y).unwrap();
        assert!((u.x - p.centre[0]).abs() < 1e-6 && (u.y - p.centre[1]).abs() < 1e-6);
        assert!(p.inside_px >= 1.0 && p.outside_px >= 1.0);
    }
    // A point where another part's outline lies within 1.5 px (two bones touching) may miss.
    assert!(
        on_edge as f64 >= 0.97 * points.len() as f64,
        "{on_edge} of {} points on the full-resolution silhouette's edge",
        points.len()
    );
    // Every side of the outline, as the rendered contour's pixels spread over it: the normals'
    // quadrants hold at least half the rendered contour's share each.
    let rendered = SilhouetteRenderer::new()
        .contour(&mesh.vertices, &mesh.triangles, &k, &pose, 200, 1)
        .unwrap();
    let quadrants = |points: &[ContourPoint]| {
        let mut n = [0usize; 4];
        for p in points {
            let a = p.normal[1].atan2(p.normal[0]);
            n[(((a + std::f64::consts::PI) / std::f64::consts::FRAC_PI_2) as usize).min(3)] += 1;
        }
        n.map(|c| c as f64 / points.len() as f64)
    };
    let (edges, pixels) = (quadrants(&points), quadrants(&rendered));
    for q in 0..4 {
        assert!(
            edges[q] >= 0.5 * pixels[q],
            "quadrant {q}: {:.2} of the points against the rendered contour's {:.2}",
            edges[q],
            pixels[q]
        );
    }
    // The same mesh again reuses the adjacency; other triangles are not taken for it.
    let again = renderer
        .contour_from_edges(&mesh.vertices, &mesh.triangles, &k, &pose, 200, 4)
        .unwrap();
    assert_eq!(again, points);
    let bad = [[0u32, 1, mesh.vertices.len() as u32]];
    assert!(
        renderer
            .contour_from_edges(&mesh.vertices, &bad, &k, &pose, 200, 4)
            .is_err()
    );
}
