//! The occluding contour of the patient's mesh from its edges: contour points exactly on the
//! projected silhouette, with a coarse render only to say which of them are seen.
//!
//! A mesh edge lies on the occluding contour (the contour generator) where one of its two
//! triangles faces the camera and the other faces away: the sign of `n_f · Y` (the triangle's
//! normal against the camera-frame position of its vertex, camera at the origin) differs. Its
//! two triangles then project onto the same side of the projected edge (for a consistently
//! oriented mesh, triangles on opposite sides would wind the same way, so face the same way), so
//! the outward normal is the edge's 2D perpendicular pointing away from them. This is the
//! silhouette edge test of non-photorealistic rendering (Markosian et al., "Real-Time
//! Nonphotorealistic Rendering", SIGGRAPH 1997; Hertzmann & Zorin, "Illustrating Smooth
//! Surfaces", SIGGRAPH 2000, §3 for the contour generator of a polygonal mesh).
//!
//! Not every contour edge is seen: parts of the contour generator lie behind the mesh or inside
//! its projection (the malleus's contour behind the incus). A silhouette rendered at a fraction
//! of the frame's resolution (16× fewer pixels at 1/4) says which are: a sampled point is kept
//! where the coarse silhouette is covered just inside it and not just outside, beyond the coarse
//! pixels' quantisation. Its position, 3D point and normal come from the edge itself, to
//! sub-pixel precision whatever the render's resolution: the pixel scan of
//! [`SilhouetteRenderer::contour`] loses that precision at a coarse render (its points move by up
//! to half a render pixel), which is why a coarse render did not serve it (docs/video.md).

use std::collections::HashMap;

use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::Vector3;

use incusreg_fit::deform::vertex_normals;

use super::contour::{ContourPoint, SilhouetteRenderer};
use crate::InferError;

/// The edges of a triangle mesh with the two triangles on them (a closed, manifold mesh: edges
/// with one triangle or more than two are left out of the contour).
#[derive(Debug, Clone, Default)]
pub(crate) struct EdgeAdjacency {
    /// The triangles these edges were found on: the cache's key.
    triangles: Vec<[u32; 3]>,
    /// (a, b, triangle, other triangle), `a < b`.
    edges: Vec<(u32, u32, u32, u32)>,
}

impl EdgeAdjacency {
    fn new(triangles: &[[u32; 3]]) -> EdgeAdjacency {
        let mut faces: HashMap<(u32, u32), Vec<u32>> = HashMap::with_capacity(triangles.len() * 2);
        for (t, tri) in triangles.iter().enumerate() {
            for i in 0..3 {
                let (a, b) = (tri[i], tri[(i + 1) % 3]);
                faces
                    .entry((a.min(b), a.max(b)))
                    .or_default()
                    .push(t as u32);
            }
        }
        let mut edges: Vec<(u32, u32, u32, u32)> = faces
            .into_iter()
            .filter(|(_, f)| f.len() == 2)
            .map(|((a, b), f)| (a, b, f[0], f[1]))
            .collect();
        // The map's order is random: sorted, the sampled points do not depend on it.
        edges.sort_unstable();
        EdgeAdjacency {
            triangles: triangles.to_vec(),
            edges,
        }
    }

    /// The adjacency of `triangles`, from the cache when it holds the same triangles.
    pub(crate) fn of<'a>(cache: &'a mut Option<EdgeAdjacency>, triangles: &[[u32; 3]]) -> &'a Self {
        if cache.as_ref().is_none_or(|c| c.triangles != triangles) {
            *cache = Some(EdgeAdjacency::new(triangles));
        }
        cache.as_ref().expect("set above")
    }
}

/// Coarse render pixels beyond a sampled point that the visibility test looks past: the coarse
/// silhouette's boundary lies within half a render pixel's diagonal of the true one.
const VISIBILITY_MARGIN: f64 = 1.0;
/// Pixels beyond a sampled point at which no projected triangle may lie (the exact test, after
/// the coarse one): a contour edge a fraction of a render pixel inside the silhouette (the zigzag
/// of a coarse mesh's contour generator, a bone's outline just inside another's) passes the
/// coarse test, and its lines would pull the pose towards an outline that is not there.
const EXACT_BEYOND_PX: f64 = 0.5;
/// Side of a cell of [`CoverageGrid`] (px).
const GRID_CELL_PX: f64 = 8.0;
/// At most this many cells: a larger projection gets larger cells.
const GRID_MAX_CELLS: f64 = 65_536.0;

/// The projected triangles binned by their bounding boxes into square cells: which triangles
/// may cover a pixel, for the exact coverage test of a point (the silhouette is the union of the
/// projected triangles, whatever their depth).
struct CoverageGrid {
    origin: [f64; 2],
    cell: f64,
    columns: usize,
    rows: usize,
    /// CSR: the triangles of cell c are `triangles[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    triangles: Vec<u32>,
}

impl CoverageGrid {
    fn new(triangles: &[[u32; 3]], projected: &[Option<[f64; 2]>]) -> CoverageGrid {
        let boxes: Vec<Option<[f64; 4]>> = triangles
            .iter()
            .map(|t| {
                let p = [
                    projected[t[0] as usize]?,
                    projected[t[1] as usize]?,
                    projected[t[2] as usize]?,
                ];
                Some([
                    p[0][0].min(p[1][0]).min(p[2][0]),
                    p[0][1].min(p[1][1]).min(p[2][1]),
                    p[0][0].max(p[1][0]).max(p[2][0]),
                    p[0][1].max(p[1][1]).max(p[2][1]),
                ])
            })
            .collect();
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for b in boxes.iter().flatten() {
            x0 = x0.min(b[0]);
            y0 = y0.min(b[1]);
            x1 = x1.max(b[2]);
            y1 = y1.max(b[3]);
        }
        if !(x1 >= x0 && y1 >= y0) {
            return CoverageGrid {
                origin: [0.0, 0.0],
                cell: 1.0,
                columns: 0,
                rows: 0,
                start: vec![0],
                triangles: Vec::new(),
            };
        }
        let area = (x1 - x0 + 1.0) * (y1 - y0 + 1.0);
        let cell = GRID_CELL_PX.max((area / GRID_MAX_CELLS).sqrt());
        let columns = ((x1 - x0) / cell).floor() as usize + 1;
        let rows = ((y1 - y0) / cell).floor() as usize + 1;
        let span = |b: &[f64; 4]| {
            (
                ((b[0] - x0) / cell) as usize,
                ((b[1] - y0) / cell) as usize,
                (((b[2] - x0) / cell) as usize).min(columns - 1),
                (((b[3] - y0) / cell) as usize).min(rows - 1),
            )
        };
        let mut count = vec![0u32; columns * rows + 1];
        for b in boxes.iter().flatten() {
            let (c0, r0, c1, r1) = span(b);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    count[r * columns + c + 1] += 1;
                }
            }
        }
        for i in 1..count.len() {
            count[i] += count[i - 1];
        }
        let mut fill = count.clone();
        let mut list = vec![0u32; *count.last().expect("one more than the cells") as usize];
        for (t, b) in boxes.iter().enumerate() {
            let Some(b) = b else { continue };
            let (c0, r0, c1, r1) = span(b);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let slot = &mut fill[r * columns + c];
                    list[*slot as usize] = t as u32;
                    *slot += 1;
                }
            }
        }
        CoverageGrid {
            origin: [x0, y0],
            cell,
            columns,
            rows,
            start: count,
            triangles: list,
        }
    }

    /// Whether a projected triangle covers the image point `u` (its edges count as covering).
    fn covers(&self, u: [f64; 2], triangles: &[[u32; 3]], projected: &[Option<[f64; 2]>]) -> bool {
        let (cx, cy) = (
            ((u[0] - self.origin[0]) / self.cell).floor(),
            ((u[1] - self.origin[1]) / self.cell).floor(),
        );
        if cx < 0.0 || cy < 0.0 || cx as usize >= self.columns || cy as usize >= self.rows {
            return false;
        }
        let c = cy as usize * self.columns + cx as usize;
        let cross = |a: [f64; 2], b: [f64; 2]| {
            (b[0] - a[0]) * (u[1] - a[1]) - (b[1] - a[1]) * (u[0] - a[0])
        };
        self.triangles[self.start[c] as usize..self.start[c + 1] as usize]
            .iter()
            .any(|&t| {
                let [Some(a), Some(b), Some(d)] =
                    triangles[t as usize].map(|v| projected[v as usize])
                else {
                    return false;
                };
                let (s0, s1, s2) = (cross(a, b), cross(b, d), cross(d, a));
                (s0 >= 0.0 && s1 >= 0.0 && s2 >= 0.0) || (s0 <= 0.0 && s1 <= 0.0 && s2 <= 0.0)
            })
    }
}

impl SilhouetteRenderer {
    /// Up to `count` contour points of the mesh at `pose` on its seen occluding contour (module
    /// documentation), spread evenly along the contour's projected length, with the visibility
    /// and the extents inside and outside read off the silhouette rendered at 1/`downscale` of
    /// the frame's resolution. Each point's `pixel_px` is 0: its centre lies on the silhouette's
    /// edge. Empty when the mesh does not project into the image; errors as
    /// [`SilhouetteRenderer::silhouette`].
    #[allow(clippy::too_many_arguments)]
    pub fn contour_from_edges(
        &mut self,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        k: &Intrinsics,
        pose: &Pose,
        count: usize,
        downscale: u32,
    ) -> Result<Vec<ContourPoint>, InferError> {
        if count == 0 {
            return Ok(Vec::new());
        }
        // Checked before the adjacency indexes the vertices with them.
        if let Some(bad) = triangles
            .iter()
            .flatten()
            .find(|&&i| i as usize >= vertices.len())
        {
            return Err(InferError::InvalidInput(format!(
                "rendering the silhouette: a triangle names vertex {bad} of {}",
                vertices.len()
            )));
        }
        let camera: Vec<Vector3<f64>> = vertices
            .iter()
            .map(|v| pose.rotation * Vector3::from(*v) + pose.translation)
            .collect();
        let projected: Vec<Option<[f64; 2]>> = camera
            .iter()
            .map(|y| k.project(y).map(|u| [u.x, u.y]))
            .collect();
        let mut adjacency = self.edges.take();
        let candidates = {
            let adj = EdgeAdjacency::of(&mut adjacency, triangles);
            contour_edges(adj, triangles, &camera, &projected)
        };
        self.edges = adjacency;
        let total: f64 = candidates.iter().map(|e| e.length).sum();
        if candidates.is_empty() || total <= 0.0 {
            return Ok(Vec::new());
        }
        let Some(sil) = self.silhouette(vertices, triangles, k, pose, downscale)? else {
            return Ok(Vec::new());
        };
        // Four candidates a kept point: some fall behind the mesh or inside its projection.
        let spacing = total / (4 * count) as f64;
        let margin = (sil.scale() * VISIBILITY_MARGIN).max(1.0) / sil.scale();
        let rotation_inv = pose.rotation.inverse();
        let mut grid = None;
        let normals = vertex_normals(vertices, triangles, 1.0);
        let mut seen = Vec::new();
        let mut carry = 0.5 * spacing;
        for e in &candidates {
            let mut s = carry;
            while s < e.length {
                // The fraction along the projection, taken as the fraction along the edge in
                // 3D (an edge spans a fraction of a millimetre at hundreds of millimetres), and
                // the centre the 3D point's own projection, as `ContourPoint::at` carries it.
                let object = vertices_lerp(vertices, e.a, e.b, s / e.length);
                let y = pose.rotation * object + pose.translation;
                let Some(c) = k.project(&y) else {
                    s += spacing;
                    continue;
                };
                let centre = [c.x, c.y];
                let out = |r: f64| {
                    [
                        centre[0] + e.normal[0] * r * sil.scale(),
                        centre[1] + e.normal[1] * r * sil.scale(),
                    ]
                };
                let beyond = [
                    centre[0] + e.normal[0] * EXACT_BEYOND_PX,
                    centre[1] + e.normal[1] * EXACT_BEYOND_PX,
                ];
                if sil.covers(out(-margin))
                    && !sil.covers(out(margin))
                    && !grid
                        .get_or_insert_with(|| CoverageGrid::new(triangles, &projected))
                        .covers(beyond, triangles, &projected)
                {
                    let t = s / e.length;
                    let normal = smooth_normal(&normals, e, t, pose, &y, k).unwrap_or(e.normal);
                    seen.push((object, centre, normal));
                }
                s += spacing;
            }
            carry = s - e.length;
        }
        let stride = seen.len().div_ceil(count).max(1);
        Ok(seen
            .into_iter()
            .step_by(stride)
            .map(|(object, centre, normal)| ContourPoint {
                object,
                centre,
                normal,
                normal_object: rotation_inv * Vector3::new(normal[0], normal[1], 0.0),
                inside_px: sil.extent(centre, normal, -1.0, true, margin),
                outside_px: sil.extent(centre, normal, 1.0, false, margin),
                pixel_px: 0.0,
            })
            .collect())
    }
}

/// A contour edge's projection.
struct ProjectedEdge {
    a: u32,
    b: u32,
    length: f64,
    /// Unit outward normal (away from the edge's two triangles).
    normal: [f64; 2],
}

/// The edges on the occluding contour at the camera-frame vertices `camera` (`projected`: their
/// projections); edges with a vertex behind the camera, or seen end-on, are left out.
fn contour_edges(
    adjacency: &EdgeAdjacency,
    triangles: &[[u32; 3]],
    camera: &[Vector3<f64>],
    projected: &[Option<[f64; 2]>],
) -> Vec<ProjectedEdge> {
    let facing: Vec<bool> = triangles
        .iter()
        .map(|t| {
            let [i, j, l] = t.map(|v| camera[v as usize]);
            (j - i).cross(&(l - i)).dot(&i) < 0.0
        })
        .collect();
    let mut out = Vec::new();
    for &(a, b, f, g) in &adjacency.edges {
        if facing[f as usize] == facing[g as usize] {
            continue;
        }
        let (Some(pa), Some(pb)) = (projected[a as usize], projected[b as usize]) else {
            continue;
        };
        let d = [pb[0] - pa[0], pb[1] - pa[1]];
        let length = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if length.is_nan() || length <= 1e-9 {
            continue;
        }
        // The third vertex of either triangle lies on the inner side.
        let third = triangles[f as usize]
            .into_iter()
            .find(|&v| v != a && v != b)
            .expect("a triangle on an edge has a third vertex");
        let Some(pc) = projected[third as usize] else {
            continue;
        };
        let mut normal = [-d[1] / length, d[0] / length];
        if normal[0] * (pc[0] - pa[0]) + normal[1] * (pc[1] - pa[1]) > 0.0 {
            normal = [-normal[0], -normal[1]];
        }
        out.push(ProjectedEdge {
            a,
            b,
            length,
            normal,
        });
    }
    out
}

/// The image's outward normal of the smooth surface the mesh stands for, at the contour point a
/// fraction `t` along `edge`, seen at `y` (camera frame): the vertex normals interpolated (Phong)
/// and projected, `J_π(Y) n / |J_π(Y) n|` (at the occluding contour the surface normal is
/// perpendicular to the viewing ray, and its projection is the silhouette's outward normal). A
/// polygonal mesh's own edge perpendicular turns by the facets' angle from one edge to the next;
/// on the tracker's six re-view sequences the two normals gave alike figures (docs/video.md).
/// `None` where the interpolated normal projects to nothing or turns more than 60° from the edge's
/// normal (a crease, a sliver), which then stands.
fn smooth_normal(
    normals: &[[f64; 3]],
    edge: &ProjectedEdge,
    t: f64,
    pose: &Pose,
    y: &Vector3<f64>,
    k: &Intrinsics,
) -> Option<[f64; 2]> {
    let n = Vector3::from(normals[edge.a as usize]) * (1.0 - t)
        + Vector3::from(normals[edge.b as usize]) * t;
    let n = pose.rotation * n;
    if y.z.is_nan() || y.z <= 0.0 {
        return None;
    }
    let j = [
        k.fx * (n.x - y.x * n.z / y.z) / y.z,
        k.fy * (n.y - y.y * n.z / y.z) / y.z,
    ];
    let len = j[0].hypot(j[1]);
    if len.is_nan() || len <= 1e-12 {
        return None;
    }
    let unit = [j[0] / len, j[1] / len];
    (unit[0] * edge.normal[0] + unit[1] * edge.normal[1] > 0.5).then_some(unit)
}

/// The object-frame point a fraction `t` of the way from vertex `a` to vertex `b`.
fn vertices_lerp(vertices: &[[f64; 3]], a: u32, b: u32, t: f64) -> Vector3<f64> {
    let (p, q) = (
        Vector3::from(vertices[a as usize]),
        Vector3::from(vertices[b as usize]),
    );
    p + (q - p) * t
}
