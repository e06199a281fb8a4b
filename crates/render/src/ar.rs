//! The AR overlay of a registered frame: the patient's ossicles, further anatomy in the same CT
//! frame (facial nerve, chorda, ...) and a planned trajectory, drawn at one pose in one place, so
//! that `incusreg pose`, `incusreg demo`, `incusreg render` and the README's pictures
//! (`examples/overlay_cases.rs`) draw alike. [`crate::overlay`] does the drawing; this module
//! holds what is drawn and its colours.

use image::RgbImage;
use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};

use crate::banner::{draw_banner, draw_box};
use crate::overlay::{MeshStyle, Polyline, default_color, draw_overlay};
use crate::{Render, RenderError, SceneMesh};

/// The white of the outlines.
pub const OUTLINE: [u8; 3] = [255, 255, 255];

/// What an AR overlay shows, in the CT frame (mm).
#[derive(Debug, Clone, Copy)]
pub struct ArScene<'a> {
    /// The registered ossicles: mesh 0, drawn in [`default_color`]`(0)`.
    pub ossicles: &'a Mesh,
    /// Further meshes in the same frame, meshes 1, 2, ... in the next default colours.
    pub anatomy: &'a [Mesh],
    /// A planned path, at least two points (e.g. the electrode's entry and target).
    pub trajectory: Option<&'a [[f64; 3]]>,
}

/// How an AR overlay draws its parts; colours of the meshes come from [`default_color`] by
/// their index in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArStyle {
    /// The ossicles' opacity (0..1) and outline.
    pub ossicles_opacity: f32,
    pub ossicles_outline: Option<[u8; 3]>,
    /// Every further mesh's.
    pub anatomy_opacity: f32,
    pub anatomy_outline: Option<[u8; 3]>,
    pub trajectory_color: [u8; 3],
    /// Line width of the trajectory (pixels).
    pub trajectory_width: f32,
}

impl ArStyle {
    /// A registered frame (`incusreg pose --overlay`, the demo): the ossicles outlined over a
    /// lighter, unoutlined anatomy, so the registered incus stands out; the trajectory red.
    pub const REGISTRATION: ArStyle = ArStyle {
        ossicles_opacity: 0.55,
        ossicles_outline: Some(OUTLINE),
        anatomy_opacity: 0.5,
        anatomy_outline: None,
        trajectory_color: [255, 60, 60],
        trajectory_width: 3.0,
    };

    /// Every mesh alike, at `opacity`, outlined or not (`incusreg render`, the README's
    /// ground-truth pictures); the trajectory green.
    pub fn uniform(opacity: f32, outline: bool) -> ArStyle {
        let outline = outline.then_some(OUTLINE);
        ArStyle {
            ossicles_opacity: opacity,
            ossicles_outline: outline,
            anatomy_opacity: opacity,
            anatomy_outline: outline,
            trajectory_color: [40, 255, 80],
            trajectory_width: 3.0,
        }
    }
}

/// Draw `scene` at `pose` over `frame` (of the camera's image size) in `style`. Returns the
/// render used (mesh `i` of its statistics is the scene's mesh `i`: the ossicles, then the
/// anatomy in order).
pub fn draw_ar(
    frame: &mut RgbImage,
    scene: &ArScene<'_>,
    style: &ArStyle,
    pose: &Pose,
    camera: &Intrinsics,
) -> Result<Render, RenderError> {
    let mut meshes = vec![SceneMesh::new(scene.ossicles, *pose)];
    let mut styles = vec![MeshStyle {
        color: default_color(0),
        opacity: style.ossicles_opacity,
        outline: style.ossicles_outline,
    }];
    for (i, m) in scene.anatomy.iter().enumerate() {
        meshes.push(SceneMesh::new(m, *pose));
        styles.push(MeshStyle {
            color: default_color(i + 1),
            opacity: style.anatomy_opacity,
            outline: style.anatomy_outline,
        });
    }
    let lines: Vec<Polyline> = scene
        .trajectory
        .iter()
        .map(|t| Polyline {
            points: t.to_vec(),
            pose: *pose,
            color: style.trajectory_color,
            width: style.trajectory_width,
        })
        .collect();
    draw_overlay(frame, &meshes, &styles, &lines, camera)
}

/// The colour of the incus box on an untrusted frame.
pub const BOX_COLOR: [u8; 3] = [255, 210, 0];

/// The overlay of a frame whose pose is not trusted: no anatomy, only the banner
/// "pose not trusted: `reason`" and, when known, the incus box `[x, y, w, h]` (frame pixels) the
/// pipeline cropped from. A wrong overlay is worse than none: it draws the facial nerve where it
/// is not.
pub fn draw_untrusted(frame: &mut RgbImage, bbox: Option<[f64; 4]>, reason: &str) {
    if let Some(b) = bbox {
        draw_box(frame, b, BOX_COLOR, 2);
    }
    draw_banner(frame, &format!("pose not trusted: {reason}"));
}

/// Mark an overlay drawn at an untrusted pose on request (`--overlay-untrusted`): the banner says
/// so, with the reason.
pub fn mark_untrusted(frame: &mut RgbImage, reason: &str) {
    draw_banner(
        frame,
        &format!("UNTRUSTED pose, drawn on request: {reason}"),
    );
}

/// The trust decision a frame's overlay is drawn by.
#[derive(Debug, Clone, Copy)]
pub struct Verdict<'a> {
    pub trusted: bool,
    /// The first reason it is not trusted (empty when trusted).
    pub reason: &'a str,
    /// The incus box `[x, y, w, h]` (frame pixels) the pipeline cropped from, when known.
    pub bbox: Option<[f64; 4]>,
}

/// A frame's overlay by its trust decision, the one policy of every command that draws one: the
/// scene at `pose` when the pose is trusted, or when `anyway` (`--overlay-untrusted`; then marked
/// untrusted); otherwise, and without a pose, no anatomy: the box and why ([`draw_untrusted`]).
pub fn draw_decided(
    frame: &mut RgbImage,
    scene: &ArScene<'_>,
    style: &ArStyle,
    pose: Option<&Pose>,
    camera: &Intrinsics,
    verdict: &Verdict<'_>,
    anyway: bool,
) -> Result<(), RenderError> {
    match pose {
        Some(pose) if verdict.trusted || anyway => {
            draw_ar(frame, scene, style, pose, camera)?;
            if !verdict.trusted {
                mark_untrusted(frame, verdict.reason);
            }
        }
        _ => draw_untrusted(frame, verdict.bbox, verdict.reason),
    }
    Ok(())
}
