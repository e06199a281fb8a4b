//! Taubin's λ|μ smoothing (Taubin, "A signal processing approach to fair surface design",
//! SIGGRAPH 1995): alternating a shrinking Laplacian step (λ > 0) and an inflating one
//! (μ < −λ) is a low-pass filter that leaves the surface's size alone. It takes out the voxel
//! staircase of a segmentation (a pattern two to three edges long) before the fit; left in, the
//! closest points zig-zag across its steps and tear the template's small triangles.

use incusreg_mesh::{Mesh, Topology};

/// λ and μ from Taubin §4 (pass-band k_PB = 1/λ + 1/μ ≈ 0.1).
const LAMBDA: f64 = 0.5;
const MU: f64 = -0.53;

/// `mesh` after `iterations` λ|μ pairs with the umbrella (uniform) Laplacian.
pub fn taubin(mesh: &Mesh, iterations: usize) -> Mesh {
    let topo = Topology::new(mesh);
    let neighbours: Vec<Vec<u32>> = (0..mesh.num_vertices())
        .map(|v| topo.vertex_neighbors(v).collect())
        .collect();
    let mut v = mesh.vertices.clone();
    for _ in 0..iterations {
        for factor in [LAMBDA, MU] {
            let next: Vec<[f64; 3]> = v
                .iter()
                .zip(&neighbours)
                .map(|(p, nb)| {
                    if nb.is_empty() {
                        return *p;
                    }
                    let k = 1.0 / nb.len() as f64;
                    let mut mean = [0.0; 3];
                    for &q in nb {
                        for d in 0..3 {
                            mean[d] += k * v[q as usize][d];
                        }
                    }
                    std::array::from_fn(|d| p[d] + factor * (mean[d] - p[d]))
                })
                .collect();
            v = next;
        }
    }
    Mesh {
        vertices: v,
        triangles: mesh.triangles.clone(),
        normals: None,
        colors: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use incusreg_mesh::shapes;

    #[test]
    fn smoothing_keeps_a_sphere_its_size_and_removes_bumps() {
        let mut m = shapes::icosphere(4);
        for (i, p) in m.vertices.iter_mut().enumerate() {
            let k = 1.0 + if i % 2 == 0 { 0.03 } else { -0.03 };
            *p = p.map(|x| x * k);
        }
        let s = taubin(&m, 20);
        let radii: Vec<f64> = s
            .vertices
            .iter()
            .map(|&p| crate::geometry::norm(p))
            .collect();
        let mean = radii.iter().sum::<f64>() / radii.len() as f64;
        let spread = radii.iter().map(|r| (r - mean).abs()).fold(0.0, f64::max);
        assert!((mean - 1.0).abs() < 0.01, "{mean}");
        assert!(spread < 0.01, "{spread}");
    }
}
