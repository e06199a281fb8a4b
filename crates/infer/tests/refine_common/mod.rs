//! The synthetic fixture of the refinement tests and benchmark: a mapped ossicles mesh rendered at
//! a known pose into the zoomed crop, the render standing in for the network's output.
//!
//! With the shared data: case 5997's mesh (+ its facial nerve and chorda as occluders) at its
//! ground-truth pose, mapped by `incusreg_geodesic` on the authors' v2 incus patch (vertices with
//! latitude ≥ 0 in coordmap/ossiclesCoordinateMapping_v2.json, poles 2315 / 1084). Without it:
//! the procedural phantom mapped on a 3 mm geodesic disk, at a pose of the same geometry.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use incusreg_geodesic::{Region, coordinate_map};
use incusreg_infer::hypotheses::CorrespondenceView;
use incusreg_infer::prior::{Side, ViewingPrior};
use incusreg_infer::score::{MappedScene, Observation, ScoreOptions, Scorer, crop_camera};
use incusreg_infer::select::{SelectInputs, SelectOptions, SelectResult, select_and_refine};
use incusreg_infer::{AtlasMap, BBox, Crop, UvInverter};
use incusreg_mesh::{Mesh, read_mesh};
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::SceneMesh;
use incusreg_render::coordmap::render_coordinate_map;
use nalgebra::{Point2, Point3, Rotation3, Vector3};

pub struct Fixture {
    pub name: &'static str,
    pub mesh: Mesh,
    pub map: AtlasMap,
    pub occluders: Vec<Mesh>,
    pub scene: MappedScene,
    pub truth: Pose,
    pub camera: Intrinsics,
    pub crop: Crop,
    /// The rendered (visibility, μ, ν) planes, `[3, S, S]`.
    pub output: Vec<f32>,
}

/// The shared data folder, unless absent or `INCUSREG_TEST_PHANTOM` is set (to exercise the
/// phantom path that runs where the data is not).
pub fn shared_data() -> Option<PathBuf> {
    if std::env::var_os("INCUSREG_TEST_PHANTOM").is_some() {
        return None;
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles");
    p.join("cases/5997/ossicles.obj").exists().then_some(p)
}

fn v2_patch(root: &Path) -> Vec<u32> {
    let text = std::fs::read(root.join("coordmap/ossiclesCoordinateMapping_v2.json")).unwrap();
    let j: serde_json::Value = serde_json::from_slice(&text).unwrap();
    j["latitude"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .filter(|(_, v)| v.as_f64().unwrap() >= 0.0)
        .map(|(i, _)| i as u32)
        .collect()
}

fn to_atlas(m: incusreg_geodesic::CoordinateMap) -> AtlasMap {
    AtlasMap {
        north: m.north,
        south: m.south,
        latitude: m.latitude,
        longitude: m.longitude,
    }
}

/// Render the fixture's (visibility, μ, ν) planes at `pose` into `crop`.
pub fn render_output(
    mesh: &Mesh,
    map: &AtlasMap,
    occluders: &[Mesh],
    pose: &Pose,
    camera: &Intrinsics,
    crop: &Crop,
) -> Vec<f32> {
    let kc = crop_camera(camera, crop);
    let mut scene = vec![SceneMesh::new(mesh, *pose)];
    scene.extend(occluders.iter().map(|m| SceneMesh::new(m, *pose)));
    let lat: Vec<f64> = map.latitude.iter().map(|x| x.unwrap_or(f64::NAN)).collect();
    let lon: Vec<f64> = map
        .longitude
        .iter()
        .map(|x| x.unwrap_or(f64::NAN))
        .collect();
    let img = render_coordinate_map(&scene, 0, &lat, &lon, &kc, None).unwrap();
    let plane = crop.size * crop.size;
    let mut out = vec![0f32; 3 * plane];
    for i in 0..plane {
        if img.mask[i] {
            out[i] = 1.0;
            out[plane + i] = img.mu[i];
            out[2 * plane + i] = img.nu[i];
        }
    }
    out
}

/// The contract's crop (scale 1.5, 64 px) around the projected bbox of the mapped region.
pub fn crop_around(mesh: &Mesh, map: &AtlasMap, pose: &Pose, camera: &Intrinsics) -> Crop {
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for (v, lat) in mesh.vertices.iter().zip(&map.latitude) {
        if lat.is_none() {
            continue;
        }
        let c = pose.rotation * Vector3::from(*v) + pose.translation;
        let (u, w) = (
            camera.fx * c.x / c.z + camera.cx,
            camera.fy * c.y / c.z + camera.cy,
        );
        lo = [lo[0].min(u), lo[1].min(w)];
        hi = [hi[0].max(u), hi[1].max(w)];
    }
    let bbox = BBox::new(lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]).unwrap();
    Crop::from_bbox(&bbox, 1.5, 64)
}

pub fn fixture() -> Fixture {
    let camera = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    let (name, mesh, map, occluders, truth) = match shared_data() {
        Some(root) => {
            let case = root.join("cases/5997");
            let mesh = read_mesh(case.join("ossicles.obj")).unwrap();
            let map = coordinate_map(
                &mesh,
                Some(2315),
                Some(1084),
                &Region::Vertices(v2_patch(&root)),
            )
            .unwrap();
            let occluders = ["facial_nerve.obj", "chorda.obj"]
                .map(|f| read_mesh(case.join(f)).unwrap())
                .to_vec();
            let truth = Pose::read_text(case.join("gt_cam_T_obj.txt")).unwrap();
            ("case 5997", mesh, to_atlas(map), occluders, truth)
        }
        None => {
            eprintln!("shared data absent (../shared/data/ossicles): using the ossicles phantom");
            let mesh = incusreg_mesh::shapes::ossicles_phantom();
            // The incus body's −z side faces the camera at this pose; map a disk on it.
            let centre = nearest_vertex(&mesh, [0.0, 0.0, -1.3]);
            let map = coordinate_map(
                &mesh,
                None,
                None,
                &Region::Disk {
                    centre,
                    radius: 3.0,
                },
            )
            .unwrap();
            let truth = Pose::new(
                Rotation3::from_euler_angles(0.2, -0.15, 0.1),
                Vector3::new(0.5, -0.3, 420.0),
            );
            ("phantom", mesh, to_atlas(map), Vec::new(), truth)
        }
    };
    let mut scene = MappedScene::new(&mesh.vertices, &mesh.triangles, &map).unwrap();
    for o in &occluders {
        scene = scene.with_occluder(&o.vertices, &o.triangles).unwrap();
    }
    let crop = crop_around(&mesh, &map, &truth, &camera);
    let output = render_output(&mesh, &map, &occluders, &truth, &camera, &crop);
    Fixture {
        name,
        mesh,
        map,
        occluders,
        scene,
        truth,
        camera,
        crop,
        output,
    }
}

fn nearest_vertex(mesh: &Mesh, p: [f64; 3]) -> u32 {
    let d = |v: &[f64; 3]| (0..3).map(|k| (v[k] - p[k]).powi(2)).sum::<f64>();
    (0..mesh.vertices.len())
        .min_by(|&a, &b| d(&mesh.vertices[a]).total_cmp(&d(&mesh.vertices[b])))
        .unwrap() as u32
}

/// The scorer of the fixture's camera and crop for `scene` and `obs`, no prior, default weights.
pub fn scorer<'a>(fx: &Fixture, scene: &'a MappedScene, obs: &'a Observation) -> Scorer<'a> {
    scorer_with(fx, scene, obs, ScoreOptions::default())
}

/// The scorer of the fixture's camera and crop for `scene` and `obs`, no prior, with `options`.
pub fn scorer_with<'a>(
    fx: &Fixture,
    scene: &'a MappedScene,
    obs: &'a Observation,
    options: ScoreOptions,
) -> Scorer<'a> {
    Scorer::new(scene, obs, &fx.camera, &fx.crop, None, options).unwrap()
}

/// Correspondences of the fixture's perfect network output through the pipeline's own inverter,
/// as the pipeline hands them over: frame points, mesh points, crop pixel indices.
pub fn correspondences(fx: &Fixture) -> (Vec<Point2<f64>>, Vec<Point3<f64>>, Vec<u32>) {
    let inv = UvInverter::new(&fx.map, &fx.mesh.triangles, 0.01).unwrap();
    let plane = 64 * 64;
    let (mut img, mut obj, mut pix) = (Vec::new(), Vec::new(), Vec::new());
    for p in 0..plane {
        if fx.output[p] <= 0.5 {
            continue;
        }
        let Some(h) = inv.locate(fx.output[plane + p] as f64, fx.output[2 * plane + p] as f64)
        else {
            continue;
        };
        let q = h.point(&fx.mesh.vertices);
        let (x, y) = fx.crop.pixel_to_frame((p % 64) as f64, (p / 64) as f64);
        img.push(Point2::new(x, y));
        obj.push(Point3::new(q[0], q[1], q[2]));
        pix.push(p as u32);
    }
    (img, obj, pix)
}

/// A prior whose mean is the truth tilted by 20° about the camera's x axis: near, not at, the
/// answer (as a prior from other patients is), with the pooled spread of one case.
pub fn test_prior(fx: &Fixture) -> ViewingPrior {
    tilted_prior(fx, 20.0)
}

/// A prior whose mean is the truth tilted by `deg` about the camera's x axis, with the pooled
/// spread of one case.
pub fn tilted_prior(fx: &Fixture, deg: f64) -> ViewingPrior {
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), deg.to_radians());
    let side = Side::of_atlas_mesh(&fx.mesh.vertices, &fx.mesh.triangles).unwrap_or(Side::Right);
    ViewingPrior::from_rotations(&[(tilt * fx.truth.rotation, side)]).unwrap()
}

/// [`select_and_refine`] on the fixture's perfect output, with its correspondences (from
/// [`correspondences`]), the given candidates and prior.
pub fn select_on_fixture(
    fx: &Fixture,
    corr: &(Vec<Point2<f64>>, Vec<Point3<f64>>, Vec<u32>),
    candidates: &[Pose],
    prior: Option<&ViewingPrior>,
    options: &SelectOptions,
) -> Option<SelectResult> {
    select_and_refine(&SelectInputs {
        correspondences: Some(CorrespondenceView {
            image: &corr.0,
            object: &corr.1,
            pixel: &corr.2,
        }),
        prior,
        ..fixture_inputs(fx, candidates, options)
    })
    .unwrap()
}

/// The fixture's perfect output as refinement inputs, with the given candidates and no
/// correspondences, prior or recess cue.
pub fn fixture_inputs<'a>(
    fx: &'a Fixture,
    candidates: &'a [Pose],
    options: &'a SelectOptions,
) -> SelectInputs<'a> {
    SelectInputs {
        scene: &fx.scene,
        crop: &fx.crop,
        network_output: &fx.output,
        allowed: None,
        camera: &fx.camera,
        correspondences: None,
        candidates,
        prior: None,
        recess: None,
        options,
    }
}

/// `pose` rotated by `deg` about `axis` through the mapped region's centroid and shifted by `shift` mm
/// (camera frame).
pub fn perturb(
    pose: &Pose,
    centroid: &Vector3<f64>,
    axis: Vector3<f64>,
    deg: f64,
    shift: Vector3<f64>,
) -> Pose {
    let q = Rotation3::new(axis.normalize() * deg.to_radians());
    let c = pose.rotation * centroid + pose.translation;
    Pose::new(q * pose.rotation, q * (pose.translation - c) + c + shift)
}

/// Rotation error (degrees) and translation error at the mapped region's centroid (mm, camera frame).
pub fn errors(est: &Pose, truth: &Pose, centroid: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let rot = incusreg_infer::prior::rotation_angle(&est.rotation, &truth.rotation).to_degrees();
    let d = (est.rotation * centroid + est.translation)
        - (truth.rotation * centroid + truth.translation);
    (rot, d)
}
