//! Adjacency, orientation, components and boundaries of a triangle soup, as the geodesic code
//! needs them (indices are `u32`; a "corner" is `3 · triangle + k`, the k-th vertex of a triangle).

use std::collections::HashMap;

use crate::GeodesicError;

/// For every vertex, the triangle corners at it (compressed rows).
#[derive(Debug, Clone)]
pub struct VertexCorners {
    offsets: Vec<u32>,
    corners: Vec<u32>,
}

impl VertexCorners {
    /// `triangles` must index below `num_vertices` (checked by the callers' validation).
    pub fn new(num_vertices: usize, triangles: &[[u32; 3]]) -> VertexCorners {
        let mut offsets = vec![0u32; num_vertices + 1];
        for tri in triangles {
            for &v in tri {
                offsets[v as usize + 1] += 1;
            }
        }
        for i in 0..num_vertices {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut corners = vec![0u32; triangles.len() * 3];
        for (t, tri) in triangles.iter().enumerate() {
            for (k, &v) in tri.iter().enumerate() {
                let slot = &mut fill[v as usize];
                corners[*slot as usize] = (3 * t + k) as u32;
                *slot += 1;
            }
        }
        VertexCorners { offsets, corners }
    }

    /// The corners at vertex `v`.
    #[inline]
    pub fn of(&self, v: u32) -> &[u32] {
        let (a, b) = (self.offsets[v as usize], self.offsets[v as usize + 1]);
        &self.corners[a as usize..b as usize]
    }

    /// A triangle other than `not` that has the edge (a, b), if any.
    pub fn other_triangle(&self, triangles: &[[u32; 3]], a: u32, b: u32, not: u32) -> Option<u32> {
        self.of(a)
            .iter()
            .map(|&c| c / 3)
            .find(|&t| t != not && triangles[t as usize].contains(&b))
    }
}

/// Connected-component label of every vertex (through triangles); isolated vertices get their
/// own label.
pub fn vertex_components(num_vertices: usize, triangles: &[[u32; 3]]) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..num_vertices as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for tri in triangles {
        let r0 = find(&mut parent, tri[0]);
        for &v in &tri[1..] {
            let r = find(&mut parent, v);
            if r != r0 {
                parent[r as usize] = r0;
            }
        }
    }
    (0..num_vertices as u32)
        .map(|v| find(&mut parent, v))
        .collect()
}

/// Check what the coordinate map needs beyond a valid mesh: no repeated vertex in a triangle,
/// no zero-area triangle, every edge shared by at most two triangles.
pub fn check_manifold(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<(), GeodesicError> {
    let mut edges: HashMap<(u32, u32), usize> = HashMap::with_capacity(triangles.len() * 2);
    for (t, &[a, b, c]) in triangles.iter().enumerate() {
        if a == b || b == c || a == c {
            return Err(GeodesicError::RepeatedVertex { triangle: t });
        }
        let (pa, pb, pc) = (
            vertices[a as usize],
            vertices[b as usize],
            vertices[c as usize],
        );
        let n = cross(sub(pb, pa), sub(pc, pa));
        // Zero area relative to the triangle's own size, so that the test does not depend on units.
        let scale = dot(sub(pb, pa), sub(pb, pa)).max(dot(sub(pc, pa), sub(pc, pa)));
        if norm(n) <= 1e-12 * scale || scale == 0.0 {
            return Err(GeodesicError::ZeroAreaTriangle { triangle: t });
        }
        for (u, v) in [(a, b), (b, c), (c, a)] {
            *edges.entry((u.min(v), u.max(v))).or_insert(0) += 1;
        }
    }
    if let Some((&(a, b), &count)) = edges
        .iter()
        .filter(|(_, n)| **n > 2)
        .min_by_key(|(e, _)| **e)
    {
        return Err(GeodesicError::NonManifoldEdge { a, b, count });
    }
    Ok(())
}

/// Re-wind triangles so that every pair of neighbours traverses their shared edge in opposite
/// directions (the ossicles files are not consistently wound), then flip each closed component
/// whose signed volume is negative so that normals point outwards. Open components keep the
/// winding of their lowest-numbered triangle. Needs a manifold mesh ([`check_manifold`]).
pub fn orient(
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<Vec<[u32; 3]>, GeodesicError> {
    let corners = VertexCorners::new(vertices.len(), triangles);
    let mut out = triangles.to_vec();
    let mut done = vec![false; triangles.len()];
    let mut stack = Vec::new();
    let mut component = Vec::new();
    for seed in 0..triangles.len() {
        if done[seed] {
            continue;
        }
        done[seed] = true;
        stack.push(seed as u32);
        component.clear();
        let mut closed = true;
        while let Some(t) = stack.pop() {
            component.push(t);
            let tri = out[t as usize];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let Some(n) = corners.other_triangle(triangles, a, b, t) else {
                    closed = false;
                    continue;
                };
                let nt = out[n as usize];
                // Consistent neighbours traverse the shared edge as (b, a).
                let same_direction = (0..3).any(|j| nt[j] == a && nt[(j + 1) % 3] == b);
                if done[n as usize] {
                    if same_direction {
                        return Err(GeodesicError::NonOrientable);
                    }
                    continue;
                }
                if same_direction {
                    out[n as usize] = [nt[0], nt[2], nt[1]];
                }
                done[n as usize] = true;
                stack.push(n);
            }
        }
        if closed {
            let volume: f64 = component
                .iter()
                .map(|&t| {
                    let [a, b, c] = out[t as usize];
                    dot(
                        vertices[a as usize],
                        cross(vertices[b as usize], vertices[c as usize]),
                    )
                })
                .sum();
            if volume < 0.0 {
                for &t in &component {
                    let tri = &mut out[t as usize];
                    tri.swap(1, 2);
                }
            }
        }
    }
    Ok(out)
}

/// Boundary loops of a consistently oriented manifold mesh, each as a vertex cycle traversed in
/// the direction of its triangles' edges (the surface lies to the left when looking along the
/// outward normal). A vertex where two loops touch is followed greedily.
pub fn boundary_loops(triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(triangles.len() * 3);
    for &[a, b, c] in triangles {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            *directed.entry((u, v)).or_insert(0) += 1;
        }
    }
    let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
    let mut starts: Vec<u32> = Vec::new();
    for (&(u, v), _) in directed.iter() {
        if !directed.contains_key(&(v, u)) {
            next.entry(u).or_default().push(v);
            starts.push(u);
        }
    }
    starts.sort_unstable();
    for list in next.values_mut() {
        list.sort_unstable();
    }
    let mut loops = Vec::new();
    for &s in &starts {
        if next.get(&s).is_none_or(|l| l.is_empty()) {
            continue;
        }
        let mut cycle = vec![s];
        let mut cur = s;
        while let Some(v) = next.get_mut(&cur).and_then(|l| l.pop()) {
            if v == s {
                break;
            }
            cycle.push(v);
            cur = v;
        }
        loops.push(cycle);
    }
    loops
}

#[inline]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub(crate) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_repairs_flipped_triangles_and_points_outwards() {
        let mut m = incusreg_mesh::shapes::icosphere(1);
        // Flip every other triangle and the whole winding.
        for (i, t) in m.triangles.iter_mut().enumerate() {
            if i % 3 == 0 {
                t.swap(0, 1);
            }
        }
        let o = orient(&m.vertices, &m.triangles).unwrap();
        for &[a, b, c] in &o {
            let (pa, pb, pc) = (
                m.vertices[a as usize],
                m.vertices[b as usize],
                m.vertices[c as usize],
            );
            let n = cross(sub(pb, pa), sub(pc, pa));
            assert!(dot(n, pa) > 0.0, "normal points inwards");
        }
        assert!(boundary_loops(&o).is_empty());
    }

    #[test]
    fn a_square_has_one_boundary_loop_and_one_component() {
        let tris = [[0, 1, 2], [0, 2, 3]];
        let loops = boundary_loops(&tris);
        assert_eq!(loops.len(), 1);
        assert_eq!(loops[0].len(), 4);
        let c = vertex_components(5, &tris);
        assert_eq!(c[0], c[3]);
        assert_ne!(c[0], c[4]);
    }

    #[test]
    fn manifold_check_rejects_fins_and_slivers() {
        let v = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, -1.0, 0.0],
        ];
        assert!(check_manifold(&v, &[[0, 1, 2], [0, 1, 3], [0, 1, 4]]).is_err());
        assert_eq!(
            check_manifold(&v, &[[0, 1, 2], [0, 1, 0]]),
            Err(GeodesicError::RepeatedVertex { triangle: 1 })
        );
        let flat = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert_eq!(
            check_manifold(&flat, &[[0, 1, 2]]),
            Err(GeodesicError::ZeroAreaTriangle { triangle: 0 })
        );
        check_manifold(&v, &[[0, 1, 2], [0, 1, 3]]).unwrap();
    }
}
