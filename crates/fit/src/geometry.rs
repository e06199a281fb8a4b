//! Similarity transforms and their closed-form least-squares fit (Umeyama 1991).

use nalgebra::{Matrix3, SVD, Vector3};
use serde::Serialize;

/// `x ↦ s R x + t`, with `R` orthogonal: a rotation, or a rotation times a reflection when
/// `det R = −1` (a left ear fitted with a right-ear template).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    pub scale: f64,
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Similarity {
    pub fn identity() -> Similarity {
        Similarity {
            scale: 1.0,
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    #[inline]
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.scale * (self.rotation * Vector3::from(p)) + self.translation;
        [q.x, q.y, q.z]
    }

    pub fn apply_all(&self, points: &[[f64; 3]]) -> Vec<[f64; 3]> {
        points.iter().map(|&p| self.apply(p)).collect()
    }

    pub fn inverse(&self) -> Similarity {
        let rt = self.rotation.transpose();
        Similarity {
            scale: 1.0 / self.scale,
            rotation: rt,
            translation: -(rt * self.translation) / self.scale,
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Similarity) -> Similarity {
        Similarity {
            scale: self.scale * other.scale,
            rotation: self.rotation * other.rotation,
            translation: self.scale * (self.rotation * other.translation) + self.translation,
        }
    }

    /// Whether the transform reflects (det R < 0).
    pub fn is_mirror(&self) -> bool {
        self.rotation.determinant() < 0.0
    }

    /// The transform as a 4×4 row-major matrix (scale folded into the upper-left block).
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        let m = self.scale * self.rotation;
        let t = self.translation;
        [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)], t.x],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)], t.y],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)], t.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }
}

/// The report's view of a similarity.
#[derive(Debug, Clone, Serialize)]
pub struct SimilarityJson {
    pub scale: f64,
    pub mirrored: bool,
    /// Row-major 4×4, `x_patient = M x_template`.
    pub matrix: [[f64; 4]; 4],
}

impl From<&Similarity> for SimilarityJson {
    fn from(s: &Similarity) -> Self {
        SimilarityJson {
            scale: s.scale,
            mirrored: s.is_mirror(),
            matrix: s.to_rows(),
        }
    }
}

/// The similarity `x ↦ s R x + t` minimising `Σ wᵢ |s R xᵢ + t − yᵢ|²` with `det R = +1`
/// (`mirror = false`) or `−1` (`mirror = true`): Umeyama, "Least-squares estimation of
/// transformation parameters between two point patterns", TPAMI 1991, eqs. (38)–(42), with the
/// sign matrix S chosen for the requested determinant. `None` for fewer than three pairs or a
/// degenerate (collinear, zero-spread) source.
pub fn umeyama(
    src: &[[f64; 3]],
    dst: &[[f64; 3]],
    weights: Option<&[f64]>,
    mirror: bool,
) -> Option<Similarity> {
    let n = src.len().min(dst.len());
    if n < 3 {
        return None;
    }
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let total: f64 = (0..n).map(w).sum();
    if total <= 0.0 {
        return None;
    }
    let mut mx = Vector3::zeros();
    let mut my = Vector3::zeros();
    for i in 0..n {
        mx += w(i) * Vector3::from(src[i]);
        my += w(i) * Vector3::from(dst[i]);
    }
    mx /= total;
    my /= total;
    let mut cov = Matrix3::zeros();
    let mut var_x = 0.0;
    for i in 0..n {
        let x = Vector3::from(src[i]) - mx;
        let y = Vector3::from(dst[i]) - my;
        cov += w(i) * y * x.transpose();
        var_x += w(i) * x.norm_squared();
    }
    cov /= total;
    var_x /= total;
    if var_x <= 1e-300 {
        return None;
    }
    let svd = SVD::new(cov, true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = svd.singular_values;
    let det_uv = (u * v_t).determinant();
    // S = diag(1, 1, σ) with σ making det(U S Vᵀ) the requested sign; SVD sorts the singular
    // values in decreasing order, so σ multiplies the smallest.
    let want = if mirror { -1.0 } else { 1.0 };
    let sigma = if det_uv * want > 0.0 { 1.0 } else { -1.0 };
    let s_mat = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, sigma));
    let rotation = u * s_mat * v_t;
    let scale = (d[0] + d[1] + sigma * d[2]) / var_x;
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let translation = my - scale * (rotation * mx);
    Some(Similarity {
        scale,
        rotation,
        translation,
    })
}

#[inline]
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline]
pub fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline]
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

#[inline]
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn umeyama_recovers_a_similarity_and_its_mirror() {
        let src: Vec<[f64; 3]> = (0..20)
            .map(|i| {
                let t = i as f64;
                [t.sin() * 3.0, (0.7 * t).cos() * 2.0, 0.1 * t * t - 1.0]
            })
            .collect();
        for mirror in [false, true] {
            let mut r = *Rotation3::from_euler_angles(0.3, -1.1, 2.0).matrix();
            if mirror {
                r *= Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
            }
            let truth = Similarity {
                scale: 1.7,
                rotation: r,
                translation: Vector3::new(10.0, -20.0, 5.0),
            };
            let dst = truth.apply_all(&src);
            let est = umeyama(&src, &dst, None, mirror).unwrap();
            assert!((est.scale - 1.7).abs() < 1e-9);
            assert!((est.rotation - r).norm() < 1e-9);
            assert!((est.translation - truth.translation).norm() < 1e-8);
            let back = est.inverse().compose(&est);
            assert!((back.rotation - Matrix3::identity()).norm() < 1e-12);
            assert!(back.translation.norm() < 1e-9);
        }
    }
}
