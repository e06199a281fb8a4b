//! Rendered sequences: meshes under object motion (out-of-plane rotation about their centroid,
//! roll, depth changes) seen by a fixed camera over a still tissue background, with a synthetic
//! instrument passing over the incus for a stretch of frames and one cut (a jump of the pose by
//! `cut_deg` about the ray through the incus), laid out by [`Timeline`]. The renderer
//! (`incusreg_render`) gives every pixel, so the truth is exact by construction; the
//! instrument is drawn over the render, so it hides the object without changing its pose.
//!
//! Shading: albedo × (ambient + diffuse |n·l|) + a specular term, with the light at the camera
//! (the microscope's coaxial illumination); normals are per vertex, area-weighted over the
//! faces of the mesh wound outward (`incusreg_mesh::orient`), flat per face where it cannot be.

use std::path::Path;

use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{Attributes, RenderOptions, SceneMesh, render};
use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::appearance::Canvas;
use crate::instrument::sweep;
use crate::review::hiding_width;
use crate::texture::{fbm, tissue};
use crate::timeline::{Timeline, smoothstep};
use crate::truth::{Appearance, Flags, FrameTruth, bop_arrays, project};
use crate::{SequenceError, downscale, frame_rng, mask_stats};

/// The pose of the demo's phantom frame (`models/phantom_demo.json`, `python -m
/// incusreg.demo_frame --seed 4`): a view inside the phantom models' training range.
pub const PHANTOM_DEMO_R: [f64; 9] = [
    0.7327877133608119,
    0.680394053975115,
    0.009278925732045711,
    -0.608081824685186,
    0.6609051567616963,
    -0.43981913129527717,
    -0.30538281162332487,
    0.31665170942394416,
    0.8980384364179113,
];
pub const PHANTOM_DEMO_T: [f64; 3] = [3.661576267478838, -0.8890882836889421, 883.7462017013047];

/// A mesh of the scene and its base colour (linear 0–255).
pub struct ScenePart {
    pub name: String,
    pub mesh: Mesh,
    pub albedo: [f32; 3],
}

/// What is rendered: the meshes (the first is the one whose pose is the truth; the others move
/// with it, as anatomy in the same CT frame does), the start pose and the camera.
pub struct Scene {
    pub source: String,
    pub parts: Vec<ScenePart>,
    pub start: Pose,
    pub camera: Intrinsics,
    /// The vertices of the first mesh that are the incus (what the instrument passes over);
    /// empty: all of them.
    pub incus_vertices: Vec<usize>,
}

const BONE: [f32; 3] = [232.0, 214.0, 180.0];
const NERVE: [f32; 3] = [238.0, 222.0, 150.0];
const CHORDA: [f32; 3] = [226.0, 196.0, 168.0];

impl Scene {
    /// The built-in procedural phantom at the demo frame's pose, microscope camera 1920×1080.
    pub fn phantom() -> Scene {
        let r = nalgebra::Matrix3::from_row_slice(&PHANTOM_DEMO_R);
        let start = Pose::new(
            Rotation3::from_matrix_unchecked(r),
            Vector3::from_column_slice(&PHANTOM_DEMO_T),
        );
        Scene {
            source: "phantom".into(),
            parts: vec![ScenePart {
                name: "ossicles phantom".into(),
                mesh: incusreg_mesh::shapes::ossicles_phantom(),
                albedo: BONE,
            }],
            start,
            camera: Intrinsics::microscope(1920, 1080),
            incus_vertices: Vec::new(),
        }
    }

    /// A case folder's ossicles (and facial nerve and chorda, when there) at its ground truth.
    /// The incus is the ossicles' vertices that project into the case's hand-drawn incus mask
    /// at the ground truth (all of them without a mask).
    pub fn case(dir: &Path) -> Result<Scene, SequenceError> {
        let case = incusreg_eval::Case::load(dir)?;
        let incus_vertices = match &case.hand_mask {
            Some(mask) => (0..case.ossicles.vertices.len())
                .filter(|&v| {
                    project(&case.gt, &case.camera, &case.ossicles.vertices[v]).is_some_and(
                        |[u, w]| {
                            u >= 0.0
                                && w >= 0.0
                                && (u as u32) < mask.width()
                                && (w as u32) < mask.height()
                                && mask.get_pixel(u as u32, w as u32).0[0] > 127
                        },
                    )
                })
                .collect(),
            None => Vec::new(),
        };
        let mut parts = vec![ScenePart {
            name: "ossicles".into(),
            mesh: case.ossicles,
            albedo: BONE,
        }];
        if let Some(m) = case.facial_nerve {
            parts.push(ScenePart {
                name: "facial nerve".into(),
                mesh: m,
                albedo: NERVE,
            });
        }
        if let Some(m) = case.chorda {
            parts.push(ScenePart {
                name: "chorda tympani".into(),
                mesh: m,
                albedo: CHORDA,
            });
        }
        Ok(Scene {
            source: case.dir.display().to_string(),
            parts,
            start: case.gt,
            camera: case.camera,
            incus_vertices,
        })
    }
}

/// How a rendered sequence moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderedOptions {
    pub frames: usize,
    pub fps: u32,
    pub seed: u64,
    /// Amplitude of the out-of-plane rotations (about the camera's x and y axes through the
    /// mesh's centroid).
    pub max_tilt_deg: f64,
    /// Amplitude of the roll about the viewing axis.
    pub max_roll_deg: f64,
    /// Amplitude of the depth change, as a share of the start depth.
    pub depth_fraction: f64,
    /// Frames at the start without motion.
    pub still_frames: usize,
    /// Sensor noise, σ in 8-bit levels.
    pub noise_sigma: f64,
    /// Frames of the instrument's pass over the incus (0: none), from 40 % of the sequence.
    pub instrument_frames: usize,
    /// The cut at 75 % of the sequence: from there on the pose is turned by this angle about
    /// the ray through the incus (`None`: no cut).
    pub cut_deg: Option<f64>,
    pub downscale: u32,
}

impl Default for RenderedOptions {
    fn default() -> Self {
        RenderedOptions {
            frames: 300,
            fps: 30,
            seed: 0,
            max_tilt_deg: 20.0,
            max_roll_deg: 10.0,
            depth_fraction: 0.1,
            still_frames: 30,
            noise_sigma: 1.5,
            instrument_frames: 15,
            cut_deg: Some(60.0),
            downscale: 1,
        }
    }
}

/// The frames of a rendered sequence, generated one at a time.
pub struct RenderedSequence {
    scene: Scene,
    /// Per part: 6 channels a vertex (object-frame normal, albedo).
    attributes: Vec<Vec<f32>>,
    background: Vec<f32>,
    options: RenderedOptions,
    timeline: Timeline,
    out_camera: Intrinsics,
    /// Centroid of the first mesh, object and start camera frames.
    centroid: [f64; 3],
    centroid_cam: Vector3<f64>,
    /// The incus's vertices (object frame) and their centroid.
    incus: Vec<[f64; 3]>,
    incus_centroid: [f64; 3],
    /// Per triangle of the first mesh: whether at least two of its corners are the incus's.
    incus_faces: Vec<bool>,
    phases: [f64; 4],
    instrument_axis_rad: f64,
    next: usize,
}

/// Prepare a rendered sequence of `scene`: normals, albedo texture and the background.
pub fn rendered_sequence(
    mut scene: Scene,
    options: RenderedOptions,
) -> Result<RenderedSequence, SequenceError> {
    crate::check_common(
        options.frames,
        options.fps,
        options.downscale,
        &scene.camera,
    )?;
    let cut = options.cut_deg.unwrap_or(0.0);
    for v in [
        options.max_tilt_deg,
        options.max_roll_deg,
        options.depth_fraction,
        options.noise_sigma,
        cut,
    ] {
        if !v.is_finite() {
            return Err(SequenceError::Invalid(
                "motion amplitudes must be finite".into(),
            ));
        }
    }
    if !(0.0..0.9).contains(&options.depth_fraction) {
        return Err(SequenceError::Invalid(
            "the depth change must be at least 0 and below 90 % of the depth".into(),
        ));
    }
    let first = scene
        .parts
        .first()
        .ok_or_else(|| SequenceError::Invalid("no mesh to render".into()))?;
    let centroid = first.mesh.vertex_centroid().ok_or_else(|| {
        SequenceError::Invalid(format!("{}: the mesh has no vertices", first.name))
    })?;
    let seed = options.seed;
    let attributes = scene
        .parts
        .iter_mut()
        .enumerate()
        .map(|(i, part)| shading_attributes(part, seed.wrapping_add(i as u64)))
        .collect();
    let centroid_cam = scene
        .start
        .transform(&nalgebra::Point3::from(centroid))
        .coords;
    let k = &scene.camera;
    let out_camera = k.downscaled(
        options.downscale,
        k.width / options.downscale,
        k.height / options.downscale,
    );
    // Tissue features of ~a tenth of the object's projected size.
    let object_px = k.fx * 8.0 / centroid_cam.z.max(1.0);
    let background = tissue(
        seed ^ 0x0071_550E,
        k.width,
        k.height,
        (object_px * 0.4).max(8.0),
    );
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x000B_1EC7);
    let phases = std::array::from_fn(|_| rng.random_range(0.0..std::f64::consts::TAU));
    let instrument_axis_rad = rng.random_range(20f64..70.0).to_radians()
        + if rng.random_bool(0.5) {
            std::f64::consts::PI
        } else {
            0.0
        };
    let vertices = &scene.parts[0].mesh.vertices;
    let incus: Vec<[f64; 3]> = if scene.incus_vertices.is_empty() {
        vertices.clone()
    } else {
        let mut v = Vec::with_capacity(scene.incus_vertices.len());
        for &i in &scene.incus_vertices {
            v.push(*vertices.get(i).ok_or_else(|| {
                SequenceError::Invalid(format!("incus vertex {i} is not a vertex of the mesh"))
            })?);
        }
        v
    };
    let first_mesh = &scene.parts[0].mesh;
    let incus_faces: Vec<bool> = if scene.incus_vertices.is_empty() {
        vec![true; first_mesh.triangles.len()]
    } else {
        let mut is_incus = vec![false; first_mesh.vertices.len()];
        scene
            .incus_vertices
            .iter()
            .for_each(|&v| is_incus[v] = true);
        first_mesh
            .triangles
            .iter()
            .map(|t| t.iter().filter(|&&v| is_incus[v as usize]).count() >= 2)
            .collect()
    };
    let n = incus.len() as f64;
    let incus_centroid = incus.iter().fold([0.0; 3], |a, p| {
        [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]
    });
    let timeline = Timeline::new(
        options.frames,
        options.instrument_frames,
        options.cut_deg.is_some(),
    );
    Ok(RenderedSequence {
        scene,
        attributes,
        background,
        options,
        timeline,
        out_camera,
        centroid,
        centroid_cam,
        incus,
        incus_centroid,
        incus_faces,
        phases,
        instrument_axis_rad,
        next: 0,
    })
}

/// Per-vertex (normal, albedo): outward normals when the mesh can be wound consistently, and
/// an albedo mottled by 3D value noise at ~1 mm.
fn shading_attributes(part: &mut ScenePart, seed: u64) -> Vec<f32> {
    let _wound_outward = incusreg_mesh::orient::orient_outward(&mut part.mesh);
    let m = &part.mesh;
    let mut normals = vec![Vector3::zeros(); m.vertices.len()];
    for t in 0..m.triangles.len() {
        let [a, b, c] = m.triangle_corners(t).map(Vector3::from);
        let n = (b - a).cross(&(c - a)); // length = twice the area: area-weighted
        for &v in &m.triangles[t] {
            normals[v as usize] += n;
        }
    }
    let mut out = Vec::with_capacity(6 * m.vertices.len());
    for (v, n) in m.vertices.iter().zip(&normals) {
        // Unoriented meshes keep their summed normals: shading is two-sided (|n·l|), so only
        // vertices whose faces cancel lose their shading.
        let n = n.try_normalize(1e-12).unwrap_or(Vector3::z());
        let mottle = 0.82 + 0.18 * fbm(seed, [v[0] * 1.3, v[1] * 1.3, v[2] * 1.3], 3);
        out.extend([n.x as f32, n.y as f32, n.z as f32]);
        out.extend(part.albedo.map(|a| a * mottle as f32));
    }
    out
}

impl RenderedSequence {
    pub fn camera(&self) -> &Intrinsics {
        &self.out_camera
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// When the instrument passes and the cut falls.
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    /// The pose at frame `i`: the smooth motion ([`Self::smooth_pose`]), then, from the cut on,
    /// turned by `cut_deg` about the ray through the incus (so the incus stays where it was
    /// and everything else jumps around it).
    pub fn pose(&self, i: usize) -> Pose {
        let pose = self.smooth_pose(i);
        match (self.timeline.after_cut(i), self.options.cut_deg) {
            (true, Some(jump)) => {
                let c = pose
                    .transform(&nalgebra::Point3::from(self.incus_centroid))
                    .coords;
                let ray = nalgebra::Unit::new_normalize(c);
                let turn = Rotation3::from_axis_angle(&ray, jump.to_radians());
                Pose::new(turn * pose.rotation, turn * (pose.translation - c) + c)
            }
            _ => pose,
        }
    }

    /// The pose without the cut: the start pose rotated about the mesh's centroid (tilts about
    /// the camera's x and y axes, roll about z) and moved along the viewing axis.
    pub fn smooth_pose(&self, i: usize) -> Pose {
        let o = &self.options;
        let still = o.still_frames.min(o.frames);
        let tau = i.saturating_sub(still) as f64 / o.fps as f64;
        let e = if i < still { 0.0 } else { smoothstep(tau) };
        let p = &self.phases;
        let from_rest = |period_s: f64, phase: f64| {
            ((std::f64::consts::TAU * tau / period_s + phase).sin() - phase.sin()) / 2.0
        };
        let ax = e * o.max_tilt_deg.to_radians() * from_rest(6.1, p[0]);
        let ay = e * o.max_tilt_deg.to_radians() * from_rest(7.7, p[1]);
        let az = e * o.max_roll_deg.to_radians() * from_rest(9.3, p[2]);
        let dz = e * o.depth_fraction * self.centroid_cam.z * from_rest(5.9, p[3]);
        let delta = Rotation3::from_axis_angle(&Vector3::x_axis(), ax)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), ay)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), az);
        let s = &self.scene.start;
        let c = self.centroid_cam;
        Pose::new(
            delta * s.rotation,
            delta * (s.translation - c) + c + Vector3::new(0.0, 0.0, dz),
        )
    }

    fn frame(&self, i: usize) -> Result<(image::RgbImage, FrameTruth), SequenceError> {
        let pose = self.pose(i);
        let k = &self.scene.camera;
        let meshes: Vec<SceneMesh<'_>> = self
            .scene
            .parts
            .iter()
            .zip(&self.attributes)
            .map(|(part, a)| {
                SceneMesh::new(&part.mesh, pose).with_attributes(Attributes::f32(a, 6))
            })
            .collect();
        let r = render(
            &meshes,
            k,
            None,
            RenderOptions {
                barycentric: false,
                attributes: true,
            },
        )
        .map_err(|e| SequenceError::Invalid(format!("rendering frame {i}: {e}")))?;
        let rot = pose.rotation;
        let mut canvas = Canvas {
            width: k.width,
            height: k.height,
            data: self.background.clone(),
        };
        let attrs = r.attributes();
        let mut first_mesh = vec![false; r.roi().len()];
        let mut incus_px = vec![false; r.roi().len()];
        for (px, target) in first_mesh.iter_mut().enumerate() {
            let Some(hit) = r.hit(px) else { continue };
            *target = hit.mesh == 0;
            incus_px[px] = hit.mesh == 0 && self.incus_faces[hit.face];
            let a = &attrs[6 * px..6 * px + 6];
            let n = rot * Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64);
            // Light and eye along the viewing axis (coaxial illumination; the view spans ~1°).
            let cos = (n.z / n.norm().max(1e-12)).abs();
            let diffuse = 0.28 + 0.72 * cos;
            let specular = 60.0 * cos.powi(40);
            for c in 0..3 {
                canvas.data[3 * px + c] = (a[3 + c] as f64 * diffuse + specular) as f32;
            }
        }
        let mut occluded_fraction = 0.0;
        if let Some((step, len)) = self.timeline.in_instrument(i) {
            // Aimed at the incus where this frame's pose puts it, wide enough to hide half of it
            // mid-pass (`review::INSTRUMENT_HIDES`), clear of it (its farthest vertex) at both ends.
            let projected: Vec<[f64; 2]> = self
                .incus
                .iter()
                .filter_map(|p| project(&pose, k, p))
                .collect();
            if let Some([cu, cv]) = project(&pose, k, &self.incus_centroid) {
                let radius_px = projected
                    .iter()
                    .map(|[u, v]| ((u - cu).powi(2) + (v - cv).powi(2)).sqrt())
                    .fold(0.0, f64::max)
                    .max(4.0);
                let width = hiding_width(&projected, [cu, cv], self.instrument_axis_rad).max(6.0);
                let shaft = sweep(
                    nalgebra::Point2::new(cu, cv),
                    radius_px,
                    self.instrument_axis_rad,
                    width,
                    step,
                    len,
                );
                let covered = shaft.draw(&mut canvas);
                let total = incus_px.iter().filter(|&&v| v).count();
                let hidden = incus_px
                    .iter()
                    .zip(&covered)
                    .filter(|(v, c)| **v && **c)
                    .count();
                if total > 0 {
                    occluded_fraction = hidden as f64 / total as f64;
                }
            }
        }
        let d = self.options.downscale;
        let mut canvas = downscale(&canvas, d);
        canvas.noise(
            self.options.noise_sigma,
            &mut frame_rng(self.options.seed, i),
        );
        let (bbox, pixels) = mask_stats(&first_mesh, k.width, k.height, d);
        let (rr, t, kk) = bop_arrays(&pose, &self.out_camera);
        Ok((
            canvas.to_rgb(),
            FrameTruth {
                index: i,
                file: None,
                timestamp_s: i as f64 / self.options.fps as f64,
                cam_r_m2c: rr,
                cam_t_m2c: t,
                cam_k: kk,
                flags: Flags {
                    occluded: occluded_fraction > 0.0,
                    cut: self.timeline.cut == Some(i),
                },
                occluded_fraction,
                centroid_px: project(&pose, &self.out_camera, &self.centroid),
                mask_bbox: bbox,
                mask_pixels: pixels,
                appearance: Appearance {
                    gain: 1.0,
                    blur_sigma_px: 0.0,
                    noise_sigma: self.options.noise_sigma,
                },
            },
        ))
    }
}

impl Iterator for RenderedSequence {
    type Item = Result<(image::RgbImage, FrameTruth), SequenceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.options.frames {
            return None;
        }
        let i = self.next;
        self.next += 1;
        Some(self.frame(i))
    }

    /// Skips frames without rendering them: every frame depends on its index only.
    fn nth(&mut self, n: usize) -> Option<Self::Item> {
        self.next = self.next.saturating_add(n).min(self.options.frames);
        self.next()
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.options.frames - self.next;
        (left, Some(left))
    }
}
