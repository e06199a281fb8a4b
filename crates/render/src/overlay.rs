//! AR overlays: registered meshes and planned trajectories drawn over a microscope frame.
//!
//! Meshes are shaded with Lambert's cosine law for a light at the camera, `I = a + (1 − a)·|n·l|`
//! with ambient `a` = [`AMBIENT`], the normal taken per face and used two-sided (`|n·l|`) because
//! the shared meshes' winding is inconsistent; each mesh has its own colour and opacity and an
//! optional outline around its visible region. Polylines (e.g. the planned electrode path, points
//! in the object/CT frame) are projected with their pose and drawn on top, antialiased by the
//! distance of each pixel centre to the projected segment.

use std::path::Path;

use image::{Rgb, RgbImage};
use incusreg_pnp::{Intrinsics, Pose};

use crate::coordmap::image_error;
use crate::{Render, RenderError, RenderOptions, SceneMesh, Z_NEAR, render};

/// Share of a colour shown on surfaces seen edge-on, so they do not vanish into black.
pub const AMBIENT: f64 = 0.3;

/// How one mesh is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshStyle {
    pub color: [u8; 3],
    /// 0 = invisible, 1 = opaque.
    pub opacity: f32,
    /// Colour of a one-pixel outline around the mesh's visible region.
    pub outline: Option<[u8; 3]>,
}

/// A 3D polyline in an object frame, drawn over everything.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    pub points: Vec<[f64; 3]>,
    /// Camera-from-object pose of `points`.
    pub pose: Pose,
    pub color: [u8; 3],
    /// Line width in pixels; the vertices are marked with discs of twice this diameter.
    pub width: f32,
}

/// A distinct default colour per mesh index (ossicles gold, then yellow, cyan, ...).
pub fn default_color(index: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 6] = [
        [235, 170, 60],
        [250, 235, 40],
        [60, 200, 255],
        [230, 80, 200],
        [120, 230, 110],
        [255, 110, 90],
    ];
    PALETTE[index % PALETTE.len()]
}

/// Draw `meshes` (with `styles`, one per mesh) and `polylines` over `frame`, whose size must be
/// the camera's image size. Returns the render used, for statistics.
pub fn draw_overlay(
    frame: &mut RgbImage,
    meshes: &[SceneMesh<'_>],
    styles: &[MeshStyle],
    polylines: &[Polyline],
    camera: &Intrinsics,
) -> Result<Render, RenderError> {
    if frame.width() != camera.width || frame.height() != camera.height {
        return Err(RenderError::InvalidInput(format!(
            "the frame is {}×{} but the camera's image is {}×{}",
            frame.width(),
            frame.height(),
            camera.width,
            camera.height
        )));
    }
    if styles.len() != meshes.len() {
        return Err(RenderError::InvalidInput(format!(
            "{} styles for {} meshes",
            styles.len(),
            meshes.len()
        )));
    }
    if let Some(s) = styles.iter().find(|s| !(0.0..=1.0).contains(&s.opacity)) {
        return Err(RenderError::InvalidInput(format!(
            "opacity {} is outside [0, 1]",
            s.opacity
        )));
    }
    let r = render(meshes, camera, None, RenderOptions::visibility())?;

    // Unit face normals in the camera frame.
    let normals: Vec<Vec<[f64; 3]>> = meshes
        .iter()
        .map(|m| {
            m.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|v| m.vertices[v as usize]);
                    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                    let n = nalgebra::Vector3::new(
                        e1[1] * e2[2] - e1[2] * e2[1],
                        e1[2] * e2[0] - e1[0] * e2[2],
                        e1[0] * e2[1] - e1[1] * e2[0],
                    );
                    let n = m.pose.rotation * n;
                    let len = n.norm();
                    if len > 0.0 {
                        [n.x / len, n.y / len, n.z / len]
                    } else {
                        [0.0, 0.0, 1.0]
                    }
                })
                .collect()
        })
        .collect();

    let (w, h) = (camera.width, camera.height);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let Some(hit) = r.hit(i) else { continue };
            let style = &styles[hit.mesh];
            let px = frame.get_pixel_mut(x, y);
            if let Some(outline) = style.outline
                && is_boundary(&r, x, y, hit.mesh)
            {
                *px = Rgb(outline);
                continue;
            }
            let n = normals[hit.mesh][hit.face];
            let d = [
                (x as f64 + 0.5 - camera.cx) / camera.fx,
                (y as f64 + 0.5 - camera.cy) / camera.fy,
                1.0,
            ];
            let cos = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]).abs()
                / (d[0] * d[0] + d[1] * d[1] + 1.0).sqrt();
            let shade = AMBIENT + (1.0 - AMBIENT) * cos;
            let a = style.opacity as f64;
            for c in 0..3 {
                let lit = style.color[c] as f64 * shade;
                px.0[c] = ((1.0 - a) * px.0[c] as f64 + a * lit)
                    .round()
                    .clamp(0.0, 255.0) as u8;
            }
        }
    }
    for line in polylines {
        draw_polyline(frame, line, camera)?;
    }
    Ok(r)
}

/// Whether a pixel of `mesh` has a 4-neighbour inside the image showing something else.
fn is_boundary(r: &Render, x: u32, y: u32, mesh: usize) -> bool {
    let (w, h) = (r.width(), r.height());
    let other = |nx: u32, ny: u32| r.hit_at(nx, ny).is_none_or(|n| n.mesh != mesh);
    (x > 0 && other(x - 1, y))
        || (x + 1 < w && other(x + 1, y))
        || (y > 0 && other(x, y - 1))
        || (y + 1 < h && other(x, y + 1))
}

/// Project and draw one polyline with antialiased width, its vertices marked by discs.
pub fn draw_polyline(
    frame: &mut RgbImage,
    line: &Polyline,
    camera: &Intrinsics,
) -> Result<(), RenderError> {
    if !(line.width.is_finite() && line.width > 0.0) {
        return Err(RenderError::InvalidInput(format!(
            "polyline width {} must be positive",
            line.width
        )));
    }
    if !line.points.iter().flatten().all(|c| c.is_finite()) {
        return Err(RenderError::InvalidInput(
            "a polyline point has a non-finite coordinate".into(),
        ));
    }
    let p = &line.pose;
    if !p
        .rotation
        .matrix()
        .iter()
        .chain(p.translation.iter())
        .all(|x| x.is_finite())
    {
        return Err(RenderError::InvalidInput(
            "the polyline's pose has non-finite entries".into(),
        ));
    }
    let cam: Vec<nalgebra::Point3<f64>> = line
        .points
        .iter()
        .map(|q| p.transform(&nalgebra::Point3::new(q[0], q[1], q[2])))
        .collect();
    let project = |c: &nalgebra::Point3<f64>| {
        [
            camera.fx * c.x / c.z + camera.cx,
            camera.fy * c.y / c.z + camera.cy,
        ]
    };
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    // Coverage per pixel, maximum over segments, so that joints are not blended twice.
    let mut coverage = vec![0f32; w * h];
    let half = line.width as f64 / 2.0;
    let mut stamp = |a: [f64; 2], b: [f64; 2], radius: f64| {
        let x0 = (a[0].min(b[0]) - radius - 1.0).floor().max(0.0);
        let x1 = (a[0].max(b[0]) + radius + 1.0).ceil().min(w as f64 - 1.0);
        let y0 = (a[1].min(b[1]) - radius - 1.0).floor().max(0.0);
        let y1 = (a[1].max(b[1]) + radius + 1.0).ceil().min(h as f64 - 1.0);
        if !(x0 <= x1 && y0 <= y1) {
            return;
        }
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        for y in y0 as usize..=y1 as usize {
            for x in x0 as usize..=x1 as usize {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let s = if len2 > 0.0 {
                    (((px - a[0]) * dx + (py - a[1]) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (px - a[0] - s * dx, py - a[1] - s * dy);
                let cov = (radius + 0.5 - (ex * ex + ey * ey).sqrt()).clamp(0.0, 1.0) as f32;
                let c = &mut coverage[y * w + x];
                *c = c.max(cov);
            }
        }
    };
    for seg in cam.windows(2) {
        let (mut a, mut b) = (seg[0], seg[1]);
        if a.z < Z_NEAR && b.z < Z_NEAR {
            continue;
        }
        // Clip the segment to the part in front of the camera.
        if a.z < Z_NEAR || b.z < Z_NEAR {
            let s = (Z_NEAR - a.z) / (b.z - a.z);
            let c = a + (b - a) * s;
            if a.z < Z_NEAR {
                a = c;
            } else {
                b = c;
            }
        }
        stamp(project(&a), project(&b), half);
    }
    for c in cam.iter().filter(|c| c.z >= Z_NEAR) {
        let q = project(c);
        stamp(q, q, line.width as f64);
    }
    for (i, cov) in coverage.iter().enumerate() {
        if *cov > 0.0 {
            let px = frame.get_pixel_mut((i % w) as u32, (i / w) as u32);
            for c in 0..3 {
                let v = (1.0 - cov) * px.0[c] as f32 + cov * line.color[c] as f32;
                px.0[c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Ok(())
}

/// Save an overlay (or any RGB image) as PNG.
pub fn save_png(img: &RgbImage, path: &Path) -> Result<(), RenderError> {
    img.save(path).map_err(|e| image_error(path, e))
}
