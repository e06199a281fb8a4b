//! Procedural meshes for tests, benchmarks and the built-in demo: an icosphere (genus 0), a torus
//! (genus 1) and an ossicles phantom (an incus with its short and long processes fused to a
//! malleus head and handle), built as a smooth implicit surface polygonised by marching
//! tetrahedra.

use std::collections::HashMap;

use crate::Mesh;

/// A unit icosphere: the icosahedron with each triangle split into four `subdivisions` times,
/// vertices pushed onto the unit sphere. `10 · 4^s + 2` vertices (s = 5 gives 10,242).
pub fn icosphere(subdivisions: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut vertices: Vec<[f64; 3]> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|&v| normalized(v))
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut midpoints: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, vertices: &mut Vec<[f64; 3]>| -> u32 {
            let key = (a.min(b), a.max(b));
            *midpoints.entry(key).or_insert_with(|| {
                let (p, q) = (vertices[a as usize], vertices[b as usize]);
                vertices.push(normalized([p[0] + q[0], p[1] + q[1], p[2] + q[2]]));
                (vertices.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        for &[a, b, c] in &triangles {
            let ab = midpoint(a, b, &mut vertices);
            let bc = midpoint(b, c, &mut vertices);
            let ca = midpoint(c, a, &mut vertices);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    Mesh {
        vertices,
        triangles,
        normals: None,
        colors: None,
    }
}

fn normalized(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

/// A torus around the z axis: tube centre at distance `major` from the axis, tube radius
/// `minor`, `n_major × n_minor` vertices. Closed, manifold, genus 1.
pub fn torus(major: f64, minor: f64, n_major: u32, n_minor: u32) -> Mesh {
    let (nu, nv) = (n_major.max(3), n_minor.max(3));
    let mut vertices = Vec::with_capacity((nu * nv) as usize);
    for i in 0..nu {
        let u = std::f64::consts::TAU * i as f64 / nu as f64;
        for j in 0..nv {
            let v = std::f64::consts::TAU * j as f64 / nv as f64;
            let r = major + minor * v.cos();
            vertices.push([r * u.cos(), r * u.sin(), minor * v.sin()]);
        }
    }
    let id = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    let mut triangles = Vec::with_capacity((2 * nu * nv) as usize);
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    Mesh {
        vertices,
        triangles,
        normals: None,
        colors: None,
    }
}

/// Polynomial smooth minimum (blend radius `k`): a union of two distance fields with a fillet,
/// so that the processes grow out of the bodies without creases (Quílez, "smooth minimum").
fn smooth_min(a: f64, b: f64, k: f64) -> f64 {
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

/// Approximate signed distance to an axis-aligned ellipsoid (Quílez's bound k0 (k0 − 1) / k1).
fn ellipsoid(p: [f64; 3], centre: [f64; 3], radii: [f64; 3]) -> f64 {
    let q: [f64; 3] = std::array::from_fn(|i| p[i] - centre[i]);
    let k0 = (0..3)
        .map(|i| (q[i] / radii[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let k1 = (0..3)
        .map(|i| (q[i] / (radii[i] * radii[i])).powi(2))
        .sum::<f64>()
        .sqrt();
    if k1 == 0.0 {
        -radii.iter().copied().fold(f64::INFINITY, f64::min)
    } else {
        k0 * (k0 - 1.0) / k1
    }
}

/// Distance to a segment a–b minus a radius varying linearly from `ra` to `rb`: a tapered
/// capsule (a process of the ossicles).
fn tapered_capsule(p: [f64; 3], a: [f64; 3], b: [f64; 3], ra: f64, rb: f64) -> f64 {
    let pa: [f64; 3] = std::array::from_fn(|i| p[i] - a[i]);
    let ba: [f64; 3] = std::array::from_fn(|i| b[i] - a[i]);
    let t = ((0..3).map(|i| pa[i] * ba[i]).sum::<f64>()
        / (0..3).map(|i| ba[i] * ba[i]).sum::<f64>())
    .clamp(0.0, 1.0);
    let d = (0..3)
        .map(|i| (pa[i] - t * ba[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    d - (ra + t * (rb - ra))
}

/// The implicit function of the ossicles phantom (mm; negative inside).
///
/// Sizes follow the real ossicles meshes (bounding box about 8 × 6–7 × 7.5 mm): an incus body
/// with a short process pointing back and a long process pointing down, ending in the
/// lenticular process; the malleus head fused to the incus body in front, with its handle
/// (manubrium) running down beside the long process.
pub fn ossicles_phantom_field(p: [f64; 3]) -> f64 {
    let incus_body = ellipsoid(p, [0.0, 0.0, 0.0], [1.5, 1.9, 1.3]);
    let short_process = tapered_capsule(p, [0.8, 0.9, -0.2], [3.2, 1.6, -1.8], 0.75, 0.35);
    let long_process = tapered_capsule(p, [0.3, -1.0, -0.3], [0.9, -4.6, -1.0], 0.5, 0.32);
    let lenticular = ellipsoid(p, [0.4, -4.9, -1.4], [0.45, 0.35, 0.45]);
    let malleus_head = ellipsoid(p, [-2.0, 0.5, 0.9], [1.3, 1.6, 1.2]);
    let malleus_neck = tapered_capsule(p, [-2.1, -0.6, 1.1], [-2.2, -1.6, 1.4], 0.6, 0.45);
    let manubrium = tapered_capsule(p, [-2.2, -1.6, 1.4], [-1.6, -4.8, 3.2], 0.45, 0.28);
    let incus = smooth_min(
        smooth_min(incus_body, short_process, 0.6),
        smooth_min(long_process, lenticular, 0.3),
        0.5,
    );
    let malleus = smooth_min(smooth_min(malleus_head, malleus_neck, 0.5), manubrium, 0.3);
    smooth_min(incus, malleus, 0.7)
}

/// A procedural ossicles phantom for the demo and tests: one closed, manifold, genus-0 surface
/// of about 4,000 vertices and the size of the real ossicles (see
/// [`ossicles_phantom_field`]), consistently wound with outward normals. Deterministic.
pub fn ossicles_phantom() -> Mesh {
    let (lo, hi) = ([-4.0, -6.0, -3.5], [4.5, 3.0, 5.0]);
    let mut mesh = crate::marching::polygonize(ossicles_phantom_field, lo, hi, 0.3);
    relax_onto_surface(&mut mesh, ossicles_phantom_field, 3);
    mesh
}

/// Marching tetrahedra leaves slivers where the surface passes close to a grid point. Each
/// round moves every vertex halfway to the mean of its neighbours (Laplacian smoothing) and
/// then back onto the zero set by Newton steps along the gradient, which evens out the
/// triangles without changing the connectivity.
fn relax_onto_surface(mesh: &mut Mesh, f: impl Fn([f64; 3]) -> f64, rounds: usize) {
    let n = mesh.vertices.len();
    let mut neighbors: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            neighbors[a as usize].push(b);
            neighbors[b as usize].push(a);
        }
    }
    for list in &mut neighbors {
        list.sort_unstable();
        list.dedup();
    }
    let gradient = |p: [f64; 3]| -> [f64; 3] {
        let h = 1e-5;
        std::array::from_fn(|d| {
            let (mut a, mut b) = (p, p);
            a[d] += h;
            b[d] -= h;
            (f(a) - f(b)) / (2.0 * h)
        })
    };
    for _ in 0..rounds {
        let old = mesh.vertices.clone();
        for v in 0..n {
            let nb = &neighbors[v];
            if nb.is_empty() {
                continue;
            }
            let mut mean = [0.0; 3];
            for &w in nb {
                for d in 0..3 {
                    mean[d] += old[w as usize][d] / nb.len() as f64;
                }
            }
            let mut p: [f64; 3] = std::array::from_fn(|d| 0.5 * (old[v][d] + mean[d]));
            for _ in 0..3 {
                let g = gradient(p);
                let g2: f64 = g.iter().map(|x| x * x).sum();
                if g2 < 1e-12 {
                    break;
                }
                let step = f(p) / g2;
                for d in 0..3 {
                    p[d] -= step * g[d];
                }
            }
            mesh.vertices[v] = p;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_has_the_expected_counts_and_lies_on_the_unit_sphere() {
        for s in 0..4 {
            let m = icosphere(s);
            assert_eq!(m.num_vertices(), 10 * 4usize.pow(s) + 2);
            assert_eq!(m.num_triangles(), 20 * 4usize.pow(s));
            m.validate().unwrap();
            for v in &m.vertices {
                let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                assert!((r - 1.0).abs() < 1e-12);
            }
        }
    }
}
