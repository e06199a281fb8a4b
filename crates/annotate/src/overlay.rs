//! The meshes at a pose as a transparent layer for the page: the project's renderer
//! ([`incusreg_render::render`]) into the window the meshes cover, shaded as the AR overlays are
//! (Lambert, light at the camera, two-sided: the shared meshes' winding is inconsistent), each
//! mesh outlined at full opacity so the outline stays readable at any fill opacity.

use image::{Rgba, RgbaImage};
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::overlay::{AMBIENT, default_color};
use incusreg_render::{Render, RenderOptions, Roi, SceneMesh, Z_NEAR, render};

use crate::AnnotateError;
use crate::case::{MeshRole, Scene};

/// The layer: its window of the frame and its pixels (RGBA, the window's size).
pub struct Layer {
    pub roi: Roi,
    pub image: RgbaImage,
    /// Covered pixels per shown mesh.
    pub pixels: Vec<(MeshRole, usize)>,
}

/// The outline colour of a mesh: white for the ossicles (as in `incusreg pose` overlays), the
/// mesh's colour lightened for the others.
fn outline_color(role: MeshRole) -> [u8; 3] {
    match role {
        MeshRole::Ossicles => [255, 255, 255],
        _ => default_color(role.index()).map(|c| c / 2 + 128),
    }
}

/// The shown meshes of `scene` at `pose` (whose meshes share it: one CT frame).
pub fn shown_meshes<'a>(
    scene: &'a Scene,
    show: [bool; 3],
    pose: &Pose,
) -> Vec<(MeshRole, SceneMesh<'a>)> {
    scene
        .meshes
        .iter()
        .filter(|m| show[m.role.index()])
        .map(|m| (m.role, SceneMesh::new(&m.mesh, *pose)))
        .collect()
}

/// The window of the frame the meshes' projection covers (a pixel of margin), `None` when they
/// project outside the frame. A mesh crossing the camera plane covers the whole frame's window.
pub fn footprint(meshes: &[(MeshRole, SceneMesh<'_>)], k: &Intrinsics) -> Option<Roi> {
    let (mut x0, mut y0, mut x1, mut y1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for (_, m) in meshes {
        for v in m.vertices {
            let p = m.pose.transform(&nalgebra::Point3::from(*v));
            if p.z <= Z_NEAR {
                return Some(Roi::full(k.width, k.height));
            }
            let u = k.fx * p.x / p.z + k.cx;
            let w = k.fy * p.y / p.z + k.cy;
            x0 = x0.min(u);
            x1 = x1.max(u);
            y0 = y0.min(w);
            y1 = y1.max(w);
        }
    }
    let clamp = |a: f64, hi: u32| a.clamp(0.0, hi as f64) as u32;
    let (a, b) = (
        clamp(x0.floor() - 1.0, k.width),
        clamp(x1.ceil() + 1.0, k.width),
    );
    let (c, d) = (
        clamp(y0.floor() - 1.0, k.height),
        clamp(y1.ceil() + 1.0, k.height),
    );
    (b > a && d > c).then(|| Roi::new(a, c, b - a, d - c))
}

/// Render the layer; `None` when no shown mesh is in view.
pub fn render_layer(
    scene: &Scene,
    show: [bool; 3],
    pose: &Pose,
    k: &Intrinsics,
    opacity: f64,
) -> Result<Option<Layer>, AnnotateError> {
    if !(0.0..=1.0).contains(&opacity) {
        return Err(AnnotateError::Input(format!(
            "opacity {opacity} is outside [0, 1]"
        )));
    }
    let meshes = shown_meshes(scene, show, pose);
    let Some(roi) = footprint(&meshes, k) else {
        return Ok(None);
    };
    let scene_meshes: Vec<SceneMesh<'_>> = meshes.iter().map(|(_, m)| *m).collect();
    let r = render(&scene_meshes, k, Some(roi), RenderOptions::visibility())
        .map_err(|e| AnnotateError::Input(format!("cannot render the pose: {e}")))?;
    let normals: Vec<Vec<[f64; 3]>> = scene_meshes.iter().map(camera_normals).collect();
    let mut image = RgbaImage::new(roi.width, roi.height);
    let mut counts = vec![0usize; meshes.len()];
    let fill_alpha = (opacity * 255.0).round() as u8;
    for y in 0..roi.height {
        for x in 0..roi.width {
            let Some(hit) = r.hit_at(x, y) else { continue };
            counts[hit.mesh] += 1;
            let role = meshes[hit.mesh].0;
            if is_boundary(&r, x, y, hit.mesh) {
                let [a, b, c] = outline_color(role);
                image.put_pixel(x, y, Rgba([a, b, c, 255]));
                continue;
            }
            let n = normals[hit.mesh][hit.face];
            let d = [
                ((roi.x + x) as f64 + 0.5 - k.cx) / k.fx,
                ((roi.y + y) as f64 + 0.5 - k.cy) / k.fy,
                1.0,
            ];
            let cos = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]).abs()
                / (d[0] * d[0] + d[1] * d[1] + 1.0).sqrt();
            let shade = AMBIENT + (1.0 - AMBIENT) * cos;
            let [a, b, c] = default_color(role.index()).map(|v| (v as f64 * shade).round() as u8);
            image.put_pixel(x, y, Rgba([a, b, c, fill_alpha]));
        }
    }
    Ok(Some(Layer {
        roi,
        image,
        pixels: meshes
            .iter()
            .zip(counts)
            .map(|((r, _), n)| (*r, n))
            .collect(),
    }))
}

/// Unit face normals in the camera frame.
fn camera_normals(m: &SceneMesh<'_>) -> Vec<[f64; 3]> {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| nalgebra::Vector3::from(m.vertices[v as usize]));
            let n = m.pose.rotation * (b - a).cross(&(c - a));
            let len = n.norm();
            if len > 0.0 {
                (n / len).into()
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

/// Whether window pixel `(x, y)` of `mesh` has a 4-neighbour showing something else; the
/// window's border counts as something else only where the window is not the frame's edge
/// (the footprint has a pixel of margin, so there it is background anyway).
fn is_boundary(r: &Render, x: u32, y: u32, mesh: usize) -> bool {
    let (w, h) = (r.width(), r.height());
    let other = |nx: u32, ny: u32| r.hit_at(nx, ny).is_none_or(|n| n.mesh != mesh);
    (x > 0 && other(x - 1, y))
        || (x + 1 < w && other(x + 1, y))
        || (y > 0 && other(x, y - 1))
        || (y + 1 < h && other(x, y + 1))
}
