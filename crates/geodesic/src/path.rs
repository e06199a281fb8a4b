//! Geodesic paths traced back from a vertex to the sources of a distance field along −∇U
//! (Kimmel & Sethian 1998 §5: "back-propagate from the end point along the gradient"), as a
//! polyline that crosses faces — not an edge path.
//!
//! U is linear on each triangle, so inside a face the path is a straight segment along −∇U. At a
//! vertex the path leaves through the face whose −∇U points into it, or along an edge, whichever
//! descends fastest. On an edge it enters the next face when that face's −∇U points into it;
//! where the two faces' gradients meet head-on (a valley of U along the edge) it follows the edge
//! down to its lower end. Every step strictly decreases U, so the trace terminates.

use crate::fmm::{Distances, FastMarching};
use crate::topology::{cross, dist, dot, norm, scale, sub};
use crate::{GeodesicError, Source};

/// Where a path point lies on the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SurfacePoint {
    Vertex(u32),
    /// The point `(1 − t) · a + t · b` strictly inside edge (a, b).
    Edge {
        a: u32,
        b: u32,
        t: f64,
    },
    /// A point inside a triangle (a point source), by barycentric coordinates.
    Face {
        triangle: u32,
        bary: [f64; 3],
    },
}

/// A polyline on the surface: consecutive points lie in the closure of one common triangle,
/// `segment_faces[i]` (for a segment along an edge, one of the edge's triangles).
#[derive(Debug, Clone, PartialEq)]
pub struct SurfacePath {
    pub points: Vec<SurfacePoint>,
    pub positions: Vec<[f64; 3]>,
    pub segment_faces: Vec<u32>,
}

impl SurfacePath {
    /// Sum of the segment lengths.
    pub fn length(&self) -> f64 {
        self.positions.windows(2).map(|w| dist(w[0], w[1])).sum()
    }
}

/// A triangle laid flat: corner 0 at the origin, corner 1 on +x, corner 2 above.
pub(crate) struct Flat {
    pub(crate) p: [[f64; 2]; 3],
}

impl Flat {
    pub(crate) fn new(v: [[f64; 3]; 3]) -> Option<Flat> {
        let ab = sub(v[1], v[0]);
        let l = norm(ab);
        let n = cross(ab, sub(v[2], v[0]));
        let nl = norm(n);
        if !(l > 0.0) || !(nl > 1e-12 * l * l) {
            return None;
        }
        let e1 = scale(ab, 1.0 / l);
        let e2 = scale(cross(n, e1), 1.0 / nl);
        let c = sub(v[2], v[0]);
        Some(Flat {
            p: [[0.0, 0.0], [l, 0.0], [dot(c, e1), dot(c, e2)]],
        })
    }

    /// −∇U in the flat coordinates for corner values u.
    fn descent(&self, u: [f64; 3]) -> [f64; 2] {
        let gx = (u[1] - u[0]) / self.p[1][0];
        let gy = (u[2] - u[0] - self.p[2][0] * gx) / self.p[2][1];
        [-gx, -gy]
    }
}

/// Snap tolerance for edge parameters: closer than this to a vertex counts as the vertex.
const SNAP: f64 = 1e-9;

/// Trace the geodesic from vertex `start` back to the sources of `field` (computed by `fm` from
/// `sources`).
pub fn trace_path(
    fm: &FastMarching,
    field: &Distances,
    sources: &[Source],
    start: u32,
) -> Result<SurfacePath, GeodesicError> {
    let verts = fm.vertices();
    let tris = fm.triangles();
    if start as usize >= verts.len() {
        return Err(GeodesicError::IndexOutOfRange {
            what: "path start vertex",
            index: start as i64,
            count: verts.len(),
            unit: "vertices",
        });
    }
    if !field.is_reachable(start as usize) {
        return Err(GeodesicError::Path(format!(
            "vertex {start} is not reachable from the sources"
        )));
    }
    let corners = crate::topology::VertexCorners::new(verts.len(), tris);
    let u = field.as_slice_inf();
    let source_vertex = |v: u32| sources.contains(&Source::Vertex(v));
    // A point source finishes the path as soon as the path touches its triangle.
    let point_source_in = |t: u32| {
        sources.iter().find_map(|s| match *s {
            Source::Point { triangle, bary } if triangle == t => Some(bary),
            _ => None,
        })
    };
    let position = |p: SurfacePoint| -> [f64; 3] {
        match p {
            SurfacePoint::Vertex(v) => verts[v as usize],
            SurfacePoint::Edge { a, b, t } => {
                let (pa, pb) = (verts[a as usize], verts[b as usize]);
                [
                    pa[0] + t * (pb[0] - pa[0]),
                    pa[1] + t * (pb[1] - pa[1]),
                    pa[2] + t * (pb[2] - pa[2]),
                ]
            }
            SurfacePoint::Face { triangle, bary } => {
                let tri = tris[triangle as usize];
                let s: f64 = bary.iter().sum();
                let mut x = [0.0; 3];
                for k in 0..3 {
                    for i in 0..3 {
                        x[i] += bary[k] / s * verts[tri[k] as usize][i];
                    }
                }
                x
            }
        }
    };
    let value = |p: SurfacePoint| -> f64 {
        match p {
            SurfacePoint::Vertex(v) => u[v as usize],
            SurfacePoint::Edge { a, b, t } => (1.0 - t) * u[a as usize] + t * u[b as usize],
            SurfacePoint::Face { .. } => 0.0,
        }
    };
    let mut path = SurfacePath {
        points: vec![],
        positions: vec![],
        segment_faces: vec![],
    };
    let push = |path: &mut SurfacePath, p: SurfacePoint, face: Option<u32>| {
        if let Some(f) = face {
            path.segment_faces.push(f);
        }
        path.points.push(p);
        path.positions.push(position(p));
    };
    push(&mut path, SurfacePoint::Vertex(start), None);
    let mut cur = SurfacePoint::Vertex(start);
    // The face the path arrived through (for edge points).
    let mut came_from: u32 = u32::MAX;
    let max_steps = 4 * tris.len() + 16;
    for _ in 0..max_steps {
        // Done at a source vertex, or inside a point source's triangle.
        match cur {
            SurfacePoint::Vertex(v) if source_vertex(v) => return Ok(path),
            _ => {}
        }
        let touching: Vec<u32> = match cur {
            SurfacePoint::Vertex(v) => corners.of(v).iter().map(|c| c / 3).collect(),
            SurfacePoint::Edge { a, b, .. } => corners
                .of(a)
                .iter()
                .map(|c| c / 3)
                .filter(|&t| tris[t as usize].contains(&b))
                .collect(),
            SurfacePoint::Face { .. } => return Ok(path),
        };
        if let Some((t, bary)) = touching
            .iter()
            .find_map(|&t| point_source_in(t).map(|b| (t, b)))
        {
            push(&mut path, SurfacePoint::Face { triangle: t, bary }, Some(t));
            return Ok(path);
        }
        let u_cur = value(cur);
        let (next, face) = match cur {
            SurfacePoint::Vertex(v) => step_from_vertex(verts, tris, &corners, u, v)
                .ok_or_else(|| GeodesicError::Path(format!("stuck at vertex {v} (U = {u_cur})")))?,
            SurfacePoint::Edge { a, b, t } => {
                step_from_edge(verts, tris, &corners, u, a, b, t, came_from)
                    .ok_or_else(|| GeodesicError::Path(format!("stuck on edge ({a}, {b})")))?
            }
            SurfacePoint::Face { .. } => unreachable!("handled above"),
        };
        if !(value(next) < u_cur) {
            return Err(GeodesicError::Path(format!(
                "U does not decrease at {next:?}"
            )));
        }
        push(&mut path, next, Some(face));
        came_from = face;
        cur = next;
    }
    Err(GeodesicError::Path("too many steps".into()))
}

fn values3(u: &[f64], tri: [u32; 3]) -> Option<[f64; 3]> {
    let v = tri.map(|i| u[i as usize]);
    v.iter().all(|x| x.is_finite()).then_some(v)
}

/// The steepest way down from vertex v: through an incident face (to a point on its opposite
/// edge) or along an incident edge.
fn step_from_vertex(
    verts: &[[f64; 3]],
    tris: &[[u32; 3]],
    corners: &crate::topology::VertexCorners,
    u: &[f64],
    v: u32,
) -> Option<(SurfacePoint, u32)> {
    let uv = u[v as usize];
    let mut best: Option<(f64, SurfacePoint, u32)> = None;
    let consider =
        |slope: f64, p: SurfacePoint, f: u32, best: &mut Option<(f64, SurfacePoint, u32)>| {
            if slope > 0.0 && best.is_none_or(|(s, _, _)| slope > s) {
                *best = Some((slope, p, f));
            }
        };
    for &c in corners.of(v) {
        let t = c / 3;
        let k = (c % 3) as usize;
        let tri = tris[t as usize];
        let order = [tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]];
        let (a, b) = (order[1], order[2]);
        for w in [a, b] {
            let uw = u[w as usize];
            let l = dist(verts[v as usize], verts[w as usize]);
            if uw.is_finite() && l > 0.0 {
                consider((uv - uw) / l, SurfacePoint::Vertex(w), t, &mut best);
            }
        }
        let (Some(vals), Some(flat)) = (
            values3(u, order),
            Flat::new(order.map(|i| verts[i as usize])),
        ) else {
            continue;
        };
        let d = flat.descent(vals);
        let slope = (d[0] * d[0] + d[1] * d[1]).sqrt();
        // d = α (a − v) + β (b − v) with α, β ≥ 0: the descent enters this face.
        let (la, bx, by) = (flat.p[1][0], flat.p[2][0], flat.p[2][1]);
        let beta = d[1] / by;
        let alpha = (d[0] - beta * bx) / la;
        if alpha >= 0.0 && beta >= 0.0 && alpha + beta > 0.0 {
            let s = beta / (alpha + beta);
            let p = if s < SNAP {
                SurfacePoint::Vertex(a)
            } else if s > 1.0 - SNAP {
                SurfacePoint::Vertex(b)
            } else {
                SurfacePoint::Edge { a, b, t: s }
            };
            consider(slope, p, t, &mut best);
        }
    }
    best.map(|(_, p, f)| (p, f))
}

/// From a point on edge (a, b) reached through face `came_from`: across the next face along its
/// −∇U, or down the edge where the gradients meet.
#[allow(clippy::too_many_arguments)]
fn step_from_edge(
    verts: &[[f64; 3]],
    tris: &[[u32; 3]],
    corners: &crate::topology::VertexCorners,
    u: &[f64],
    a: u32,
    b: u32,
    t: f64,
    came_from: u32,
) -> Option<(SurfacePoint, u32)> {
    if let Some(f) = corners.other_triangle(tris, a, b, came_from) {
        let tri = tris[f as usize];
        let c = *tri.iter().find(|&&x| x != a && x != b)?;
        let order = [a, b, c];
        if let (Some(vals), Some(flat)) = (
            values3(u, order),
            Flat::new(order.map(|i| verts[i as usize])),
        ) {
            let d = flat.descent(vals);
            if d[1] > 0.0 {
                // Leave through (a, c) or (c, b), or at c.
                let p = [t * flat.p[1][0], 0.0];
                let cc = flat.p[2];
                let hit = |q0: [f64; 2], q1: [f64; 2]| -> Option<(f64, f64)> {
                    // p + s d = q0 + r (q1 − q0)
                    let e = [q1[0] - q0[0], q1[1] - q0[1]];
                    let den = d[0] * (-e[1]) - d[1] * (-e[0]);
                    if den.abs() < 1e-300 {
                        return None;
                    }
                    let w = [q0[0] - p[0], q0[1] - p[1]];
                    let s = (w[0] * (-e[1]) - w[1] * (-e[0])) / den;
                    let r = (d[0] * w[1] - d[1] * w[0]) / den;
                    (s > 0.0 && (-SNAP..=1.0 + SNAP).contains(&r)).then_some((s, r.clamp(0.0, 1.0)))
                };
                let on_ac = hit(flat.p[0], cc);
                let on_bc = hit(flat.p[1], cc);
                let pick = match (on_ac, on_bc) {
                    (Some(x), Some(y)) => Some(if x.0 <= y.0 { (a, x.1) } else { (b, y.1) }),
                    (Some(x), None) => Some((a, x.1)),
                    (None, Some(y)) => Some((b, y.1)),
                    (None, None) => None,
                };
                if let Some((from, r)) = pick {
                    let q = if r > 1.0 - SNAP {
                        SurfacePoint::Vertex(c)
                    } else if r < SNAP {
                        SurfacePoint::Vertex(from)
                    } else {
                        SurfacePoint::Edge {
                            a: from,
                            b: c,
                            t: r,
                        }
                    };
                    return Some((q, f));
                }
            }
        }
    }
    // The gradients meet on the edge: follow it down.
    let (ua, ub) = (u[a as usize], u[b as usize]);
    let here = (1.0 - t) * ua + t * ub;
    let lower = if ua <= ub { a } else { b };
    (u[lower as usize] < here).then_some((SurfacePoint::Vertex(lower), came_from))
}
