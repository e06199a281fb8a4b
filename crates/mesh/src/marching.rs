//! Polygonising an implicit surface {p : f(p) = 0} by marching tetrahedra.
//!
//! Each grid cube is split into the six tetrahedra of its Kuhn (Freudenthal) triangulation —
//! the paths 000 → 111 that raise one axis at a time — which matches across neighbouring cubes.
//! The surface is then the zero set of the piecewise-linear interpolant of f on that
//! tetrahedral mesh, which is a closed 2-manifold whenever f is non-zero at every grid point and
//! negative nowhere on the grid's border (Allgower & Georg, "Numerical Continuation Methods",
//! ch. 15). Vertices lie on grid edges and are welded by edge, so the output is indexed and
//! watertight, and every triangle is wound with its normal pointing towards increasing f.

use std::collections::HashMap;

use crate::Mesh;

/// Polygonise `f < 0` (the inside) over the box `[lo, hi]` sampled every `spacing`.
///
/// `f` must be positive on the box's border for the result to be closed. Grid values that are
/// exactly zero are nudged outward so that no surface vertex coincides with a grid point.
pub fn polygonize(f: impl Fn([f64; 3]) -> f64, lo: [f64; 3], hi: [f64; 3], spacing: f64) -> Mesh {
    let n: [usize; 3] =
        std::array::from_fn(|i| (((hi[i] - lo[i]) / spacing).ceil() as usize).max(1) + 1);
    let point = |i: usize, j: usize, k: usize| {
        [
            lo[0] + i as f64 * spacing,
            lo[1] + j as f64 * spacing,
            lo[2] + k as f64 * spacing,
        ]
    };
    let index = |i: usize, j: usize, k: usize| (k * n[1] + j) * n[0] + i;
    let mut values = vec![0.0; n[0] * n[1] * n[2]];
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let v = f(point(i, j, k));
                values[index(i, j, k)] = if v == 0.0 { f64::MIN_POSITIVE } else { v };
            }
        }
    }
    // The six Kuhn tetrahedra: axis orders (a, b, c) → corners 0, e_a, e_a + e_b, 1.
    const ORDERS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut edge_vertex: HashMap<(usize, usize), u32> = HashMap::new();
    for k in 0..n[2] - 1 {
        for j in 0..n[1] - 1 {
            for i in 0..n[0] - 1 {
                let corner = [i, j, k];
                for order in ORDERS {
                    let mut c = corner;
                    let mut tet = [[0usize; 3]; 4];
                    tet[0] = c;
                    for (s, &axis) in order.iter().enumerate() {
                        c[axis] += 1;
                        tet[s + 1] = c;
                    }
                    let ids = tet.map(|t| index(t[0], t[1], t[2]));
                    let inside: Vec<usize> = (0..4).filter(|&q| values[ids[q]] < 0.0).collect();
                    if inside.is_empty() || inside.len() == 4 {
                        continue;
                    }
                    let outside: Vec<usize> = (0..4).filter(|&q| values[ids[q]] >= 0.0).collect();
                    let mut crossing = |a: usize, b: usize| -> u32 {
                        let (ga, gb) = (ids[a], ids[b]);
                        let key = (ga.min(gb), ga.max(gb));
                        *edge_vertex.entry(key).or_insert_with(|| {
                            let (pa, pb) = (
                                point(tet[a][0], tet[a][1], tet[a][2]),
                                point(tet[b][0], tet[b][1], tet[b][2]),
                            );
                            let (fa, fb) = (values[ga], values[gb]);
                            let t = fa / (fa - fb);
                            vertices.push(std::array::from_fn(|d| pa[d] + t * (pb[d] - pa[d])));
                            (vertices.len() - 1) as u32
                        })
                    };
                    let polygon: Vec<u32> = if inside.len() == 1 || inside.len() == 3 {
                        // One corner separated from the other three: a triangle.
                        let (lone, others) = if inside.len() == 1 {
                            (inside[0], outside.clone())
                        } else {
                            (outside[0], inside.clone())
                        };
                        others.iter().map(|&o| crossing(lone, o)).collect()
                    } else {
                        // Two and two: a quadrilateral, corners in cyclic order.
                        let (a, b) = (inside[0], inside[1]);
                        let (c, d) = (outside[0], outside[1]);
                        vec![
                            crossing(a, c),
                            crossing(a, d),
                            crossing(b, d),
                            crossing(b, c),
                        ]
                    };
                    // Orient towards increasing f: the outward direction is from the inside
                    // corners' centroid to the outside corners' centroid.
                    let centroid = |qs: &[usize]| -> [f64; 3] {
                        let mut s = [0.0; 3];
                        for &q in qs {
                            let p = point(tet[q][0], tet[q][1], tet[q][2]);
                            for d in 0..3 {
                                s[d] += p[d] / qs.len() as f64;
                            }
                        }
                        s
                    };
                    let (ci, co) = (centroid(&inside), centroid(&outside));
                    let outward: [f64; 3] = std::array::from_fn(|d| co[d] - ci[d]);
                    for t in 1..polygon.len() - 1 {
                        let tri = [polygon[0], polygon[t], polygon[t + 1]];
                        let [p0, p1, p2] = tri.map(|v| vertices[v as usize]);
                        let u: [f64; 3] = std::array::from_fn(|d| p1[d] - p0[d]);
                        let w: [f64; 3] = std::array::from_fn(|d| p2[d] - p0[d]);
                        let normal = [
                            u[1] * w[2] - u[2] * w[1],
                            u[2] * w[0] - u[0] * w[2],
                            u[0] * w[1] - u[1] * w[0],
                        ];
                        let s: f64 = (0..3).map(|d| normal[d] * outward[d]).sum();
                        triangles.push(if s >= 0.0 {
                            tri
                        } else {
                            [tri[0], tri[2], tri[1]]
                        });
                    }
                }
            }
        }
    }
    Mesh {
        vertices,
        triangles,
        normals: None,
        colors: None,
    }
}
