//! Closest points on a triangle mesh: a k-d tree over the vertices finds the nearest few, and
//! the exact closest point is taken over the triangles around them.
//!
//! For meshes whose triangles are not much larger than the query distance (both the atlas and a
//! CT segmentation at 0.2–0.4 mm) the true closest triangle touches one of the nearest vertices;
//! `NEAREST` of them make the rare exception (a long sliver) negligible.

use std::num::NonZeroUsize;

use incusreg_mesh::Mesh;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::geometry::{add, dot, scale, sub};

/// How many nearest vertices contribute candidate triangles.
const NEAREST: usize = 4;

/// A closest-point query's answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    pub point: [f64; 3],
    pub distance: f64,
    pub triangle: u32,
}

/// A triangle mesh indexed for closest-point queries.
pub struct Surface {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Triangles around each vertex (CSR: `faces[start[v]..start[v + 1]]`).
    start: Vec<u32>,
    faces: Vec<u32>,
    tree: ImmutableKdTree<f64, 3>,
}

impl Surface {
    /// Index `mesh`; it must have at least one vertex.
    pub fn new(mesh: &Mesh) -> Surface {
        Surface::from_parts(mesh.vertices.clone(), mesh.triangles.clone())
    }

    pub fn from_parts(vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Surface {
        let n = vertices.len();
        let mut count = vec![0u32; n + 1];
        for t in &triangles {
            for &v in t {
                count[v as usize + 1] += 1;
            }
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let start = count.clone();
        let mut fill = count;
        let mut faces = vec![0u32; *start.last().unwrap_or(&0) as usize];
        for (f, t) in triangles.iter().enumerate() {
            for &v in t {
                faces[fill[v as usize] as usize] = f as u32;
                fill[v as usize] += 1;
            }
        }
        // Indices are u32 like the mesh's, so construction cannot overflow them.
        let tree = ImmutableKdTree::new_from_slice(&vertices).expect("fewer than 2^32 vertices");
        Surface {
            vertices,
            triangles,
            start,
            faces,
            tree,
        }
    }

    /// The unit normal of triangle `f` by its winding (zero for a degenerate one or `u32::MAX`).
    pub fn face_normal(&self, f: u32) -> [f64; 3] {
        let Some(t) = self.triangles.get(f as usize) else {
            return [0.0; 3];
        };
        let [a, b, c] = t.map(|v| self.vertices[v as usize]);
        let n = crate::geometry::cross(sub(b, a), sub(c, a));
        let l = crate::geometry::norm(n);
        if l > 0.0 { n.map(|x| x / l) } else { n }
    }

    /// The nearest vertex and its distance.
    pub fn nearest_vertex(&self, p: [f64; 3]) -> (u32, f64) {
        let nn = self
            .tree
            .query(&p)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        (nn.item, nn.distance.sqrt())
    }

    /// The closest point of the surface to `p`.
    pub fn closest(&self, p: [f64; 3]) -> Closest {
        let near = self
            .tree
            .query(&p)
            .nearest_n::<SquaredEuclidean<f64>>(NonZeroUsize::new(NEAREST).expect("non-zero"))
            .execute();
        let mut best = Closest {
            point: [f64::NAN; 3],
            distance: f64::INFINITY,
            triangle: u32::MAX,
        };
        for nn in &near {
            let v = nn.item as usize;
            for &f in &self.faces[self.start[v] as usize..self.start[v + 1] as usize] {
                let [a, b, c] = self.triangles[f as usize];
                let q = closest_on_triangle(
                    p,
                    self.vertices[a as usize],
                    self.vertices[b as usize],
                    self.vertices[c as usize],
                );
                let d2 = dot(sub(q, p), sub(q, p));
                if d2 < best.distance {
                    best = Closest {
                        point: q,
                        distance: d2,
                        triangle: f,
                    };
                }
            }
        }
        if best.triangle == u32::MAX {
            // Vertices without triangles: the nearest vertex is all there is.
            let (v, d) = self.nearest_vertex(p);
            return Closest {
                point: self.vertices[v as usize],
                distance: d,
                triangle: u32::MAX,
            };
        }
        best.distance = best.distance.sqrt();
        best
    }
}

/// The closest point of triangle abc to p (Ericson, "Real-Time Collision Detection", §5.1.5):
/// the Voronoi region of p among the triangle's vertices, edges and face.
pub fn closest_on_triangle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return add(a, scale(ab, v));
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return add(a, scale(ac, w));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return add(b, scale(sub(c, b), w));
    }
    let denom = va + vb + vc;
    if denom.abs() < 1e-300 {
        // A degenerate triangle: its edges hold the answer.
        return [
            closest_on_segment(p, a, b),
            closest_on_segment(p, b, c),
            closest_on_segment(p, a, c),
        ]
        .into_iter()
        .min_by(|x, y| dot(sub(*x, p), sub(*x, p)).total_cmp(&dot(sub(*y, p), sub(*y, p))))
        .expect("three candidates");
    }
    let v = vb / denom;
    let w = vc / denom;
    add(a, add(scale(ab, v), scale(ac, w)))
}

fn closest_on_segment(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    if l2 <= 0.0 {
        return a;
    }
    let t = (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0);
    add(a, scale(ab, t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use incusreg_mesh::shapes;

    #[test]
    fn closest_point_on_a_sphere_is_radial() {
        let m = shapes::icosphere(4);
        let s = Surface::new(&m);
        for p in [[2.0, 0.3, -0.1], [0.1, 0.2, 0.3], [-0.5, -0.9, 0.4]] {
            let c = s.closest(p);
            let r = crate::geometry::norm(p);
            // The polyhedron lies within 0.3 % of the unit sphere at this subdivision.
            assert!((c.distance - (r - 1.0).abs()).abs() < 5e-3, "{p:?} {c:?}");
        }
    }

    #[test]
    fn triangle_regions() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let q = closest_on_triangle([0.2, 0.2, 1.0], a, b, c);
        assert!(crate::geometry::dist(q, [0.2, 0.2, 0.0]) < 1e-12);
        assert_eq!(closest_on_triangle([-1.0, -1.0, 0.0], a, b, c), a);
        assert_eq!(
            closest_on_triangle([0.5, -1.0, 0.0], a, b, c),
            [0.5, 0.0, 0.0]
        );
        let q = closest_on_triangle([1.0, 1.0, 0.0], a, b, c);
        assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.5).abs() < 1e-12);
    }
}
