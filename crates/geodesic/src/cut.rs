//! Cutting a surface open along a path (the prime meridian p), for the longitude's dl and dr.
//!
//! The path's edge crossings are inserted as new vertices and the faces it crosses are split so
//! that p becomes a chain of mesh edges; then every interior vertex of the chain is duplicated:
//! the faces on the left of p (walking from its first point to its last, seen from outside) keep
//! the vertex, those on the right get the copy. The two ends (the poles) stay single: the cut
//! ends there. Distances from the originals on the chain are then distances to the left side of
//! p on the cut surface, distances from the copies distances to its right side.

use std::collections::HashMap;

use crate::GeodesicError;
use crate::path::{SurfacePath, SurfacePoint};
use crate::topology::{VertexCorners, cross, dot, norm, scale, sub};

/// Edge crossings closer than this fraction of the edge to an end are moved onto that vertex, so
/// that splitting faces never makes slivers; the path moves by at most 5 % of an edge.
const SNAP_FRACTION: f64 = 0.05;

/// The surface cut open along a path. Vertices `0..n` are the input's, in order.
#[derive(Debug, Clone)]
pub struct CutSurface {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// The path as vertices of this mesh, on its left side (ends included).
    pub left: Vec<u32>,
    /// The same chain on the right side (the copies; the ends are shared with `left`).
    pub right: Vec<u32>,
}

/// Cut consistently oriented `triangles` open along `path` (from a vertex to a vertex, through
/// vertices and edge points only).
pub fn cut_along(
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    path: &SurfacePath,
) -> Result<CutSurface, GeodesicError> {
    let mut verts = vertices.to_vec();
    // 1. Path points to vertices, inserting edge crossings.
    let mut edge_points: HashMap<(u32, u32), Vec<(f64, u32)>> = HashMap::new();
    let mut chain: Vec<u32> = Vec::with_capacity(path.points.len());
    let mut chain_faces: Vec<u32> = Vec::with_capacity(path.points.len());
    for (i, p) in path.points.iter().enumerate() {
        let v = match *p {
            SurfacePoint::Vertex(v) => v,
            SurfacePoint::Edge { a, t, .. } if t <= SNAP_FRACTION => a,
            SurfacePoint::Edge { b, t, .. } if t >= 1.0 - SNAP_FRACTION => b,
            SurfacePoint::Edge { a, b, t } => {
                let (lo, hi, s) = if a < b { (a, b, t) } else { (b, a, 1.0 - t) };
                let (pl, ph) = (verts[lo as usize], verts[hi as usize]);
                verts.push([
                    pl[0] + s * (ph[0] - pl[0]),
                    pl[1] + s * (ph[1] - pl[1]),
                    pl[2] + s * (ph[2] - pl[2]),
                ]);
                let nv = (verts.len() - 1) as u32;
                edge_points.entry((lo, hi)).or_default().push((s, nv));
                nv
            }
            SurfacePoint::Face { .. } => {
                return Err(GeodesicError::Path(
                    "the meridian passes through a face interior".into(),
                ));
            }
        };
        if i > 0 {
            let f = path.segment_faces[i - 1];
            if chain.last() == Some(&v) {
                continue;
            }
            chain_faces.push(f);
        }
        chain.push(v);
    }
    if chain.len() < 2 {
        return Err(GeodesicError::Path("the meridian is a single point".into()));
    }
    {
        let mut seen = chain.clone();
        seen.sort_unstable();
        if seen.windows(2).any(|w| w[0] == w[1]) {
            return Err(GeodesicError::Path(
                "the meridian visits a vertex twice".into(),
            ));
        }
    }
    for list in edge_points.values_mut() {
        list.sort_by(|x, y| x.0.total_cmp(&y.0));
    }
    // 2. Re-triangulate the faces with new points on their edges or a chord of the path.
    let mut chords: HashMap<u32, Vec<(u32, u32)>> = HashMap::new();
    for (i, &f) in chain_faces.iter().enumerate() {
        chords.entry(f).or_default().push((chain[i], chain[i + 1]));
    }
    let mut tris: Vec<[u32; 3]> = Vec::with_capacity(triangles.len() + 4 * chain.len());
    for (f, &tri) in triangles.iter().enumerate() {
        let mut polygon: Vec<u32> = Vec::with_capacity(6);
        let mut touched = false;
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            polygon.push(a);
            if let Some(list) = edge_points.get(&(a.min(b), a.max(b))) {
                touched = true;
                if a < b {
                    polygon.extend(list.iter().map(|x| x.1));
                } else {
                    polygon.extend(list.iter().rev().map(|x| x.1));
                }
            }
        }
        let face_chords = chords.get(&(f as u32));
        if !touched && face_chords.is_none() {
            tris.push(tri);
            continue;
        }
        // 2-D positions of the polygon's points in the face's plane (they lie on its boundary).
        let origin = vertices[tri[0] as usize];
        let ab = sub(vertices[tri[1] as usize], origin);
        let nrm = cross(ab, sub(vertices[tri[2] as usize], origin));
        if !(norm(nrm) > 0.0) {
            return Err(GeodesicError::Path(format!(
                "the meridian crosses degenerate triangle {f}"
            )));
        }
        let e1 = scale(ab, 1.0 / norm(ab));
        let e2 = cross(nrm, e1);
        let e2 = scale(e2, 1.0 / norm(e2));
        let to2 = |v: u32| {
            let d = sub(verts[v as usize], origin);
            [dot(d, e1), dot(d, e2)]
        };
        let mut pieces = vec![polygon];
        for &(x, y) in face_chords.into_iter().flatten() {
            let Some(pi) = pieces.iter().position(|p| p.contains(&x) && p.contains(&y)) else {
                return Err(GeodesicError::Path(format!(
                    "a meridian segment leaves triangle {f}"
                )));
            };
            let piece = &pieces[pi];
            let n = piece.len();
            let ix = piece.iter().position(|&v| v == x).unwrap_or(0);
            let iy = piece.iter().position(|&v| v == y).unwrap_or(0);
            if (ix + 1) % n == iy || (iy + 1) % n == ix {
                continue; // along the boundary already
            }
            let (s, e) = (ix.min(iy), ix.max(iy));
            let first: Vec<u32> = piece[s..=e].to_vec();
            let mut second: Vec<u32> = piece[e..].to_vec();
            second.extend_from_slice(&piece[..=s]);
            pieces[pi] = first;
            pieces.push(second);
        }
        for piece in pieces {
            ear_clip(&piece, &to2, &mut tris).map_err(|()| {
                GeodesicError::Path(format!(
                    "could not re-triangulate triangle {f} along the meridian"
                ))
            })?;
        }
    }
    // 3. Duplicate the chain's interior vertices for the faces on its right.
    let corners = VertexCorners::new(verts.len(), &tris);
    let mut right = vec![chain[0]];
    for i in 1..chain.len() - 1 {
        let (prev, v, next) = (chain[i - 1], chain[i], chain[i + 1]);
        let around: Vec<u32> = corners.of(v).iter().map(|c| c / 3).collect();
        // Counter-clockwise (seen from outside) from the edge to `next` to the edge to `prev`.
        let mut left_fan: Vec<u32> = Vec::new();
        let mut cur = next;
        for _ in 0..around.len() {
            let Some(&t) = around.iter().find(|&&t| {
                let tr = tris[t as usize];
                (0..3).any(|k| tr[k] == v && tr[(k + 1) % 3] == cur)
            }) else {
                break;
            };
            left_fan.push(t);
            let tr = tris[t as usize];
            let k = (0..3).find(|&k| tr[k] == v).unwrap_or(0);
            cur = tr[(k + 2) % 3];
            if cur == prev {
                break;
            }
        }
        if cur != prev {
            return Err(GeodesicError::Path(format!(
                "the meridian runs along the boundary of the surface at vertex {v}"
            )));
        }
        verts.push(verts[v as usize]);
        let copy = (verts.len() - 1) as u32;
        for &t in &around {
            if !left_fan.contains(&t) {
                for x in tris[t as usize].iter_mut() {
                    if *x == v {
                        *x = copy;
                    }
                }
            }
        }
        right.push(copy);
    }
    right.push(*chain.last().unwrap_or(&chain[0]));
    Ok(CutSurface {
        vertices: verts,
        triangles: tris,
        left: chain,
        right,
    })
}

/// Triangulate a convex polygon whose points may be collinear (points on a triangle's edges),
/// counter-clockwise in `to2`, without zero-area triangles: clip the best-shaped ear whose
/// removal leaves a polygon of positive area.
fn ear_clip(
    polygon: &[u32],
    to2: &impl Fn(u32) -> [f64; 2],
    out: &mut Vec<[u32; 3]>,
) -> Result<(), ()> {
    let mut poly: Vec<(u32, [f64; 2])> = polygon.iter().map(|&v| (v, to2(v))).collect();
    let area2 = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let poly_area2 = |p: &[(u32, [f64; 2])]| -> f64 {
        (0..p.len())
            .map(|i| {
                let (a, b) = (p[i].1, p[(i + 1) % p.len()].1);
                a[0] * b[1] - a[1] * b[0]
            })
            .sum()
    };
    if poly.len() < 3 {
        return Err(());
    }
    let scale = poly_area2(&poly).abs().max(1e-300);
    while poly.len() > 3 {
        let n = poly.len();
        let mut best: Option<(f64, usize)> = None;
        for i in 0..n {
            let (a, b, c) = (poly[(i + n - 1) % n].1, poly[i].1, poly[(i + 1) % n].1);
            let ar = area2(a, b, c);
            if ar <= 1e-9 * scale {
                continue;
            }
            let mut rest = poly.clone();
            rest.remove(i);
            if poly_area2(&rest) <= 1e-9 * scale {
                continue;
            }
            let l2 = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            let quality = ar / (l2(a, b) + l2(b, c) + l2(c, a));
            if best.is_none_or(|(q, _)| quality > q) {
                best = Some((quality, i));
            }
        }
        let (_, i) = best.ok_or(())?;
        let n = poly.len();
        out.push([poly[(i + n - 1) % n].0, poly[i].0, poly[(i + 1) % n].0]);
        poly.remove(i);
    }
    if area2(poly[0].1, poly[1].1, poly[2].1) <= 1e-9 * scale {
        return Err(());
    }
    out.push([poly[0].0, poly[1].0, poly[2].0]);
    Ok(())
}
