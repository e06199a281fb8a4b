//! The fast paths of the library (single-band fused setup and rasterization, four triangles
//! set up per AVX2 register, four-column SIMD rows, the pose-once [`PosedScene`], back-face
//! culling of closed meshes) and every other path give the outputs of the renderer before them
//! (a frozen copy in `tests/reference/raster.rs`): coverage, mesh and triangle ids, and the bits
//! of depth, barycentrics and attributes — on the real incus crops of the shared cases (when the
//! data is present) and on synthetic scenes built to hit the edge cases (slivers, shared edges,
//! exact ties between coplanar duplicates, near-plane clipping, windows narrower than four
//! columns, reused buffers).
//!
//! Bit for bit, with one allowance: culling the back faces of a closed mesh (`src/facing.rs`)
//! provably leaves the coverage unchanged, but where the near and the far side of the surface
//! meet (at the silhouette) their `1/z` can round to a tie that the reference gave to the far
//! side in scene order. There, and only there, the triangle may differ; the depths must agree
//! to 10⁻⁶ relative, and such pixels must be rare. Everything else, coverage everywhere
//! included, is compared bit for bit.

mod common;
#[path = "reference/raster.rs"]
mod reference;

use incusreg_mesh::read_mesh;
use incusreg_mesh::shapes::icosphere;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{
    Attributes, PosedScene, Render, RenderOptions, Roi, SceneMesh, render, render_into,
    render_posed, render_posed_into,
};
use nalgebra::{Rotation3, Vector3};

/// SplitMix64: a small seeded generator, so the synthetic scenes are the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One scene mesh as owned data, with optional f64 attributes (`channels` per vertex).
struct Owned {
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    pose: Pose,
    attributes: Option<(Vec<f64>, usize)>,
}

impl Owned {
    fn scene(&self) -> SceneMesh<'_> {
        let m = SceneMesh {
            vertices: &self.vertices,
            triangles: &self.triangles,
            pose: self.pose,
            attributes: None,
        };
        match &self.attributes {
            Some((a, c)) => m.with_attributes(Attributes::f64(a, *c)),
            None => m,
        }
    }

    fn reference(&self) -> reference::SceneMesh<'_> {
        let m = reference::SceneMesh {
            vertices: &self.vertices,
            triangles: &self.triangles,
            pose: self.pose,
            attributes: None,
        };
        match &self.attributes {
            Some((a, c)) => m.with_attributes(reference::Attributes::f64(a, *c)),
            None => m,
        }
    }
}

fn ref_options(o: RenderOptions) -> reference::RenderOptions {
    reference::RenderOptions {
        barycentric: o.barycentric,
        attributes: o.attributes,
    }
}

/// Assert that `new` and `old` are the same render: bit for bit, except for the triangle at
/// depth ties of the two sides of a closed surface (see the module notes). Returns the number of
/// such pixels.
fn assert_identical(new: &Render, old: &reference::Render, what: &str) -> usize {
    assert_eq!(new.width(), old.width(), "{what}: width");
    assert_eq!(new.height(), old.height(), "{what}: height");
    assert_eq!(new.channels(), old.channels(), "{what}: channels");
    assert_eq!(new.mask(), old.mask(), "{what}: coverage");
    let (mesh, face) = (new.mesh_ids(), new.face_ids());
    let (old_mesh, old_face) = (old.mesh_ids(), old.face_ids());
    let nc = new.channels();
    let mut ties = 0;
    for i in 0..mesh.len() {
        let (d, od) = (new.depth()[i], old.depth()[i]);
        if (mesh[i], face[i]) != (old_mesh[i], old_face[i]) {
            assert_eq!(mesh[i], old_mesh[i], "{what}: mesh id at pixel {i}");
            assert!(
                (d - od).abs() <= 1e-6 * od,
                "{what}: pixel {i} shows triangle {} at depth {d}, the reference {} at {od}",
                face[i],
                old_face[i]
            );
            ties += 1;
            continue;
        }
        assert_eq!(d.to_bits(), od.to_bits(), "{what}: depth at pixel {i}");
        if !old.barycentric().is_empty() {
            let bits = |b: [f32; 3]| b.map(f32::to_bits);
            assert_eq!(
                new.barycentric().get(i).copied().map(bits),
                Some(bits(old.barycentric()[i])),
                "{what}: barycentrics at pixel {i}"
            );
        } else {
            assert!(new.barycentric().is_empty(), "{what}: barycentrics");
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&new.attributes()[i * nc..(i + 1) * nc]),
            bits(&old.attributes()[i * nc..(i + 1) * nc]),
            "{what}: attributes at pixel {i}"
        );
    }
    assert_eq!(new.attributes().len(), old.attributes().len(), "{what}");
    let covered = new.covered();
    assert!(
        ties <= 2 + covered / 1000,
        "{what}: {ties} of {covered} pixels show another triangle than the reference"
    );
    ties
}

/// Every way of rendering `roi` of `meshes` — `render`, `render_into` a buffer last used for
/// `previous` (another window of the same size), `render_posed` and `render_posed_into` — against
/// the reference. Returns the number of covered pixels and of pixels showing another triangle
/// at a depth tie.
fn check_window(
    meshes: &[Owned],
    camera: &Intrinsics,
    roi: Option<Roi>,
    previous: Option<Roi>,
    options: RenderOptions,
    what: &str,
) -> (usize, usize) {
    let scene: Vec<SceneMesh<'_>> = meshes.iter().map(Owned::scene).collect();
    let old_scene: Vec<reference::SceneMesh<'_>> = meshes.iter().map(Owned::reference).collect();
    let old_roi = roi.map(|r| reference::Roi::new(r.x, r.y, r.width, r.height));
    let old = reference::render(&old_scene, camera, old_roi, ref_options(options)).unwrap();
    // Rendered once before, so that closed meshes take the culled path (their windings are
    // computed the second time a thread sees them).
    render(&scene, camera, roi, options).unwrap();
    let new = render(&scene, camera, roi, options).unwrap();
    let ties = assert_identical(&new, &old, &format!("{what}: render"));

    let posed = PosedScene::new(&scene, camera).unwrap();
    assert_identical(
        &render_posed(&posed, roi, options).unwrap(),
        &old,
        &format!("{what}: render_posed"),
    );
    if let Some(prev) = previous {
        let mut target = render(&scene, camera, Some(prev), options).unwrap();
        render_into(&mut target, &scene, camera, roi, options).unwrap();
        assert_identical(
            &target,
            &old,
            &format!("{what}: render_into after {prev:?}"),
        );
        let mut target = render_posed(&posed, Some(prev), options).unwrap();
        render_posed_into(&mut target, &posed, roi, options).unwrap();
        assert_identical(
            &target,
            &old,
            &format!("{what}: render_posed_into after {prev:?}"),
        );
    }
    (new.covered(), ties)
}

#[test]
fn real_incus_crops_match_the_reference() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let mesh = read_mesh(data.join("cases/5997/ossicles.obj")).unwrap();
    let pose = common::gt_pose(&data, "5997");
    let attrs = common::authors_uv(&data);
    let ossicles = [Owned {
        vertices: mesh.vertices.clone(),
        triangles: mesh.triangles.clone(),
        pose,
        attributes: Some((attrs, 2)),
    }];
    // The zoom of the criterion bench (the incus patch ~56 px across: a 171×96 image) and the
    // full microscope image.
    let s = 0.089;
    let zoomed =
        Intrinsics::new(50_000.0 * s, 50_000.0 * s, 960.0 * s, 540.0 * s, 171, 96).unwrap();
    let mut covered = 0;
    let mut previous = None;
    for y in (0..=32).step_by(8) {
        for x in (0..=107).step_by(13) {
            let roi = Roi::new(x, y, 64, 64);
            covered += check_window(
                &ossicles,
                &zoomed,
                Some(roi),
                previous,
                RenderOptions::default(),
                &format!("5997 zoomed crop {roi:?}"),
            )
            .0;
            previous = Some(roi);
        }
    }
    assert!(
        covered > 10_000,
        "the crops see the ossicles ({covered} px)"
    );
    let full = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    for options in [RenderOptions::default(), RenderOptions::visibility()] {
        let n = check_window(
            &ossicles,
            &full,
            None,
            Some(Roi::full(1920, 1080)),
            options,
            "5997 full image",
        )
        .0;
        assert!(n > 100_000);
    }
    // Windows of the full image: a crop, one large enough for the banded parallel path, and
    // thin strips (narrower than the four-column rows).
    for roi in [
        Roi::new(700, 300, 64, 64),
        Roi::new(500, 200, 400, 300),
        Roi::new(900, 100, 3, 700),
        Roi::new(300, 540, 900, 2),
    ] {
        check_window(
            &ossicles,
            &full,
            Some(roi),
            Some(Roi::new(0, 0, roi.width, roi.height)),
            RenderOptions::default(),
            &format!("5997 full-image window {roi:?}"),
        );
    }
}

#[test]
fn real_crops_of_every_case_and_perturbed_poses_match_the_reference() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let mut rng = Rng(0x0551_C1E5);
    let mut ties = 0;
    let mut covered = 0;
    for case in ["5997", "6088", "6742"] {
        let mesh = read_mesh(data.join("cases").join(case).join("ossicles.obj")).unwrap();
        let gt = common::gt_pose(&data, case);
        let (zoomed, roi, attrs) = common::incus_crop(&data, &mesh, &gt);
        // Poses turned by up to ±20° about each axis through the ossicles' centroid (camera
        // frame), so that other sides of the closed surface face the camera.
        let n = mesh.vertices.len() as f64;
        let centroid = mesh.vertices.iter().fold(Vector3::zeros(), |a, v| {
            a + Vector3::new(v[0], v[1], v[2]) / n
        });
        let c = gt.rotation * centroid + gt.translation;
        let mut previous = None;
        for trial in 0..6 {
            let pose = if trial == 0 {
                gt
            } else {
                let d = Rotation3::from_euler_angles(
                    rng.uniform(-0.35, 0.35),
                    rng.uniform(-0.35, 0.35),
                    rng.uniform(-0.35, 0.35),
                );
                Pose::new(d * gt.rotation, d * (gt.translation - c) + c)
            };
            let ossicles = [Owned {
                vertices: mesh.vertices.clone(),
                triangles: mesh.triangles.clone(),
                pose,
                attributes: Some((attrs.clone(), 2)),
            }];
            for (options, shift) in [
                (RenderOptions::default(), 0),
                (RenderOptions::visibility(), 8),
            ] {
                let r = Roi::new(
                    (roi.x + shift).min(zoomed.width - 64),
                    (roi.y + shift).min(zoomed.height - 64),
                    64,
                    64,
                );
                let (n, t) = check_window(
                    &ossicles,
                    &zoomed,
                    Some(r),
                    previous,
                    options,
                    &format!("{case} pose {trial} crop {r:?}"),
                );
                covered += n;
                ties += t;
                previous = Some(r);
            }
            let (n, t) = check_window(
                &ossicles,
                &zoomed,
                None,
                None,
                RenderOptions::default(),
                &format!("{case} pose {trial} whole zoomed image"),
            );
            covered += n;
            ties += t;
        }
    }
    eprintln!("{covered} covered pixels, {ties} showing another triangle at a depth tie");
    assert!(
        covered > 50_000,
        "the crops see the ossicles ({covered} px)"
    );
    // The allowance is for rare ties, not a habit.
    assert!(ties * 2000 < covered, "{ties} tied pixels of {covered}");
}

/// A soup of random triangles of 0.2–8 px around the image centre at ~400 mm, some sharing
/// edges (strips), some exact coplanar duplicates (ties decided by scene order), with f64
/// attributes including NaN.
fn soup(rng: &mut Rng, n: usize, z: f64, pixel_mm: f64) -> Owned {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    while triangles.len() < n {
        let size = rng.uniform(0.2, 8.0) * pixel_mm;
        let c = [
            rng.uniform(-40.0, 40.0) * pixel_mm,
            rng.uniform(-40.0, 40.0) * pixel_mm,
            z + rng.uniform(-1.0, 1.0),
        ];
        let base = vertices.len() as u32;
        // A strip of four vertices: two triangles sharing an edge, in random windings.
        for _ in 0..4 {
            vertices.push([
                c[0] + rng.uniform(-size, size),
                c[1] + rng.uniform(-size, size),
                c[2] + rng.uniform(-0.01, 0.01),
            ]);
        }
        let flip = |t: [u32; 3], f: bool| if f { [t[0], t[2], t[1]] } else { t };
        triangles.push(flip([base, base + 1, base + 2], rng.next() & 1 == 0));
        triangles.push(flip([base + 1, base + 3, base + 2], rng.next() & 1 == 0));
        if rng.next().is_multiple_of(8) {
            // An exact duplicate: the same depth everywhere, so the first in scene order wins.
            triangles.push([base + 2, base + 1, base]);
        }
    }
    let attributes = (0..vertices.len() * 3)
        .map(|i| {
            if i % 97 == 0 {
                f64::NAN
            } else {
                rng.uniform(-1.0, 1.0)
            }
        })
        .collect();
    Owned {
        vertices,
        triangles,
        pose: Pose::new(
            Rotation3::from_euler_angles(0.0, 0.0, rng.uniform(-3.0, 3.0)),
            Vector3::new(0.0, 0.0, 0.0),
        ),
        attributes: Some((attributes, 3)),
    }
}

#[test]
fn synthetic_scenes_match_the_reference() {
    let mut rng = Rng(0x5EED_2026);
    // A small camera (crops render on one thread) and the microscope (banded, in parallel).
    let small = Intrinsics::new(4000.0, 4000.0, 80.0, 60.0, 160, 120).unwrap();
    let pixel_mm = 400.0 / 4000.0;
    for trial in 0..4 {
        let a = soup(&mut rng, 3000, 400.0, pixel_mm);
        let b = soup(&mut rng, 1500, 400.5, pixel_mm);
        let meshes = [a, b];
        let mut previous = None;
        for roi in [
            Roi::new(0, 0, 64, 64),
            Roi::new(48, 28, 64, 64),
            Roi::new(96, 56, 64, 64),
            Roi::new(10, 10, 3, 64),
            Roi::new(70, 0, 1, 120),
            Roi::new(0, 59, 160, 2),
            Roi::new(40, 30, 80, 60),
        ] {
            for options in [
                RenderOptions::default(),
                RenderOptions::visibility(),
                RenderOptions {
                    barycentric: false,
                    attributes: true,
                },
            ] {
                check_window(
                    &meshes,
                    &small,
                    Some(roi),
                    previous.filter(|p: &Roi| p.width == roi.width && p.height == roi.height),
                    options,
                    &format!("soup {trial} {roi:?} {options:?}"),
                );
            }
            previous = Some(roi);
        }
        check_window(
            &meshes,
            &small,
            None,
            None,
            RenderOptions::default(),
            &format!("soup {trial} full"),
        );
    }
    // The microscope camera: the soup at 400 mm spans the image centre, the full image takes the
    // banded parallel path.
    let micro = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    let meshes = [soup(&mut rng, 4000, 400.0, 400.0 / 50_000.0 * 10.0)];
    for roi in [
        None,
        Some(Roi::new(900, 500, 64, 64)),
        Some(Roi::new(600, 300, 700, 500)),
    ] {
        check_window(
            &meshes,
            &micro,
            roi,
            roi.or(Some(Roi::full(1920, 1080))),
            RenderOptions::default(),
            &format!("microscope soup {roi:?}"),
        );
    }
}

#[test]
fn spheres_through_the_near_plane_match_the_reference() {
    // Spheres with every other winding flipped, one crossing the near plane (clipped pieces),
    // one around the camera, one in front; poses that tilt them.
    let m = icosphere(3);
    let sphere = |r: f64, centre: [f64; 3], flip_every: usize| Owned {
        vertices: m
            .vertices
            .iter()
            .map(|p| [p[0] * r, p[1] * r, p[2] * r])
            .collect(),
        triangles: m
            .triangles
            .iter()
            .enumerate()
            .map(|(i, t)| {
                if i % flip_every == 0 {
                    [t[0], t[2], t[1]]
                } else {
                    *t
                }
            })
            .collect(),
        pose: Pose::new(
            Rotation3::from_euler_angles(0.3, -0.7, 1.1),
            Vector3::new(centre[0], centre[1], centre[2]),
        ),
        attributes: Some((
            m.vertices
                .iter()
                .flat_map(|p| [p[0], p[1] * p[2]])
                .collect(),
            2,
        )),
    };
    let meshes = [
        sphere(2.0, [0.1, -0.05, 1.0], 2),
        sphere(30.0, [0.0, 0.0, 0.0], 3),
        sphere(0.5, [0.02, 0.01, 3.0], 5),
    ];
    let camera = Intrinsics::new(300.0, 300.0, 64.0, 48.0, 128, 96).unwrap();
    let mut previous = None;
    for roi in [
        None,
        Some(Roi::new(0, 0, 64, 64)),
        Some(Roi::new(64, 32, 64, 64)),
        Some(Roi::new(30, 20, 2, 50)),
    ] {
        check_window(
            &meshes,
            &camera,
            roi,
            previous,
            RenderOptions::default(),
            &format!("spheres {roi:?}"),
        );
        previous = roi.filter(|r| r.width == 64);
    }
}

#[test]
fn a_posed_scene_rejects_bad_windows_and_inputs_like_render() {
    let m = icosphere(2);
    let pose = Pose::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 5.0));
    let camera = Intrinsics::new(100.0, 100.0, 32.0, 32.0, 64, 64).unwrap();
    let scene = [SceneMesh {
        vertices: &m.vertices,
        triangles: &m.triangles,
        pose,
        attributes: None,
    }];
    let posed = PosedScene::new(&scene, &camera).unwrap();
    let before = render_posed(&posed, None, RenderOptions::default()).unwrap();
    let mut target = before.clone();
    for roi in [Roi::new(0, 0, 0, 8), Roi::new(60, 0, 8, 8)] {
        let err = render_posed_into(&mut target, &posed, Some(roi), RenderOptions::default());
        assert!(err.is_err(), "{roi:?} is rejected");
        assert_eq!(
            target.face_ids(),
            before.face_ids(),
            "target left unchanged"
        );
    }
    let bad = [SceneMesh {
        pose: Pose::new(Rotation3::identity(), Vector3::new(f64::NAN, 0.0, 5.0)),
        ..scene[0]
    }];
    assert!(PosedScene::new(&bad, &camera).is_err());
}
