//! Picking the mesh point under a click: the renderer says which triangle is seen at the clicked
//! pixel (its face id), and the point is where the click's ray meets that triangle's plane
//! (Möller & Trumbore, "Fast, minimum storage ray-triangle intersection", 1997), so a click
//! between pixel centres (a zoomed view) picks between them too.

use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::{RenderOptions, Roi, SceneMesh, render};
use nalgebra::Vector3;

use crate::AnnotateError;
use crate::case::{MeshRole, Pair, Scene};
use crate::overlay::shown_meshes;

/// The surface point at frame point `(u, v)` (continuous pixel coordinates) of the shown meshes
/// at `pose`, as a pair's mesh half; `None` over background.
pub fn pick(
    scene: &Scene,
    show: [bool; 3],
    pose: &Pose,
    k: &Intrinsics,
    u: f64,
    v: f64,
) -> Result<Option<(MeshRole, usize, [f64; 3])>, AnnotateError> {
    if !(u.is_finite()
        && v.is_finite()
        && u >= 0.0
        && v >= 0.0
        && u < k.width as f64
        && v < k.height as f64)
    {
        return Err(AnnotateError::Input(format!(
            "the point ({u}, {v}) is outside the {}×{} frame",
            k.width, k.height
        )));
    }
    let meshes = shown_meshes(scene, show, pose);
    let scene_meshes: Vec<SceneMesh<'_>> = meshes.iter().map(|(_, m)| *m).collect();
    let roi = Roi::new(u.floor() as u32, v.floor() as u32, 1, 1);
    let r = render(&scene_meshes, k, Some(roi), RenderOptions::default())
        .map_err(|e| AnnotateError::Input(format!("cannot render the pose: {e}")))?;
    let Some(hit) = r.hit(0) else { return Ok(None) };
    let m = &scene_meshes[hit.mesh];
    let corners = m.triangles[hit.face].map(|i| {
        let p = m
            .pose
            .transform(&nalgebra::Point3::from(m.vertices[i as usize]));
        p.coords
    });
    let ray = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    let b = ray_plane_barycentric(&ray, &corners).unwrap_or_else(|| {
        let b = r.barycentric()[0];
        [b[0] as f64, b[1] as f64, b[2] as f64]
    });
    Ok(Some((meshes[hit.mesh].0, hit.face, b)))
}

/// Barycentric weights of the point where the ray from the camera centre along `dir` meets the
/// plane of triangle `t` (camera frame); `None` when the ray is parallel to it.
fn ray_plane_barycentric(dir: &Vector3<f64>, t: &[Vector3<f64>; 3]) -> Option<[f64; 3]> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = dir.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-12 * e1.norm() * e2.norm() * dir.norm() {
        return None;
    }
    let s = -t[0];
    let b1 = s.dot(&p) / det;
    let q = s.cross(&e1);
    let b2 = dir.dot(&q) / det;
    Some([1.0 - b1 - b2, b1, b2])
}

/// A pair from a frame point and a pick.
pub fn pair(uv: [f64; 2], picked: (MeshRole, usize, [f64; 3])) -> Pair {
    Pair {
        uv,
        mesh: picked.0,
        face: picked.1,
        barycentric: picked.2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ray_meets_the_plane_where_the_weights_say() {
        let t = [
            Vector3::new(-1.0, -1.0, 10.0),
            Vector3::new(2.0, -1.0, 11.0),
            Vector3::new(0.0, 2.0, 12.0),
        ];
        let w = [0.2, 0.5, 0.3];
        let p = t[0] * w[0] + t[1] * w[1] + t[2] * w[2];
        let b = ray_plane_barycentric(&(p / p.z), &t).unwrap();
        for i in 0..3 {
            assert!((b[i] - w[i]).abs() < 1e-12, "{b:?}");
        }
    }
}
