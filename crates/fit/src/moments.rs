//! Volume, centroid and second moments of the solid a closed surface encloses.
//!
//! Solid moments, not surface or vertex ones: a CT segmentation's staircase adds area and its
//! vertex density follows the voxel grid, while the enclosed volume changes little, so the
//! frames of the template and the patient agree (divergence theorem over the tetrahedra
//! (o, a, b, c) of each triangle; ∫ x xᵀ dV over a tetrahedron p₀…p₃ of volume V is
//! V/20 (Σ pᵢ pᵢᵀ + s sᵀ) with s = Σ pᵢ — Tonon, J. Math. Stat. 2004).

use incusreg_mesh::Mesh;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// The enclosed solid's volume (mm³), centroid and covariance (mm²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolidMoments {
    pub volume: f64,
    pub centroid: Vector3<f64>,
    pub covariance: Matrix3<f64>,
}

impl SolidMoments {
    /// Moments of a closed, outward-wound mesh (a negative volume means inward winding: the
    /// moments are then those of the same solid, the signs cancel).
    pub fn of(mesh: &Mesh) -> SolidMoments {
        // Tetrahedra from a point near the solid keep the sums well conditioned far from the
        // origin (CT frames are tens of mm away).
        let o = mesh
            .vertex_centroid()
            .map(Vector3::from)
            .unwrap_or_else(Vector3::zeros);
        let mut volume = 0.0;
        let mut first = Vector3::zeros();
        let mut second = Matrix3::zeros();
        for t in 0..mesh.num_triangles() {
            let [a, b, c] = mesh.triangle_corners(t).map(|p| Vector3::from(p) - o);
            let v = a.dot(&b.cross(&c)) / 6.0;
            let s = a + b + c; // the fourth corner is the origin
            volume += v;
            first += v * s / 4.0;
            second += v / 20.0
                * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
        }
        if volume.abs() < 1e-300 {
            return SolidMoments {
                volume: 0.0,
                centroid: o,
                covariance: Matrix3::zeros(),
            };
        }
        let mean = first / volume;
        let covariance = second / volume - mean * mean.transpose();
        SolidMoments {
            volume: volume.abs(),
            centroid: mean + o,
            covariance,
        }
    }

    /// Principal axes as the columns of an orthogonal matrix, ordered by increasing variance,
    /// and the variances.
    pub fn principal_axes(&self) -> (Matrix3<f64>, Vector3<f64>) {
        let eig = SymmetricEigen::new(self.covariance);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
        let axes = Matrix3::from_columns(&order.map(|i| eig.eigenvectors.column(i).into_owned()));
        let values = Vector3::new(
            eig.eigenvalues[order[0]],
            eig.eigenvalues[order[1]],
            eig.eigenvalues[order[2]],
        );
        (axes, values)
    }
}

/// Σ a · (b × c) / 6 over the triangles: the enclosed volume, negative for inward winding.
pub fn signed_volume(mesh: &Mesh) -> f64 {
    incusreg_mesh::orient::signed_volume(mesh, 0..mesh.num_triangles())
}

#[cfg(test)]
mod tests {
    use super::*;
    use incusreg_mesh::shapes;

    #[test]
    fn moments_of_a_stretched_sphere() {
        let mut m = shapes::icosphere(4);
        for v in &mut m.vertices {
            *v = [3.0 * v[0] + 40.0, 2.0 * v[1] - 25.0, v[2] + 60.0];
        }
        let s = SolidMoments::of(&m);
        let pi = std::f64::consts::PI;
        // Ellipsoid: V = 4/3 π abc, variances a²/5, b²/5, c²/5.
        assert!((s.volume / (4.0 / 3.0 * pi * 6.0) - 1.0).abs() < 0.01);
        assert!((s.centroid - Vector3::new(40.0, -25.0, 60.0)).norm() < 1e-9);
        let (axes, var) = s.principal_axes();
        for (k, expect) in [1.0 / 5.0, 4.0 / 5.0, 9.0 / 5.0].iter().enumerate() {
            assert!((var[k] / expect - 1.0).abs() < 0.02, "{var:?}");
        }
        assert!(axes.column(2).x.abs() > 0.999);
    }
}
