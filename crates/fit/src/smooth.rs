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
    fn smoothing_takes_the_staircase_out_of_a_voxelised_sphere_and_keeps_its_size() {
        let mut mesh = shapes::icosphere(5);
        for p in &mut mesh.vertices {
            *p = p.map(|x| 2.0 * x);
        }
        let mut o = crate::synthetic::ScanOptions::at(0.25, 1);
        (o.noise, o.stray_voxels, o.blur_voxels) = (0.0, 0, 0.0);
        let seg = crate::synthetic::simulate_segmentation(&mesh, &o);
        let deviation = |m: &Mesh| -> (f64, f64) {
            let r: Vec<f64> = m
                .vertices
                .iter()
                .map(|&p| crate::geometry::norm(p))
                .collect();
            let mean = r.iter().sum::<f64>() / r.len() as f64;
            let rms = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt();
            (mean, rms)
        };
        let (_, before) = deviation(&seg);
        let (mean, after) = deviation(&taubin(&seg, 10));
        assert!(after < 0.8 * before, "rms deviation {before} -> {after}");
        assert!((mean - 2.0).abs() < 0.03, "mean radius {mean}");
    }
}
