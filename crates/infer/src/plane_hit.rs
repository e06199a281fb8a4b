//! Where a camera ray meets a triangle's plane, as barycentrics of the triangle: Möller–Trumbore
//! ("Fast, minimum storage ray/triangle intersection", 1997) without its inside test, so that a
//! pixel's ray read against the triangle the renderer found there gives the surface point (or
//! attribute) exactly, in f64, without a per-pixel barycentric buffer.

use nalgebra::Vector3;

/// The barycentrics `[1 − b₁ − b₂, b₁, b₂]` of the point where the ray from the camera centre
/// along `ray` meets the plane of the triangle `v` (camera frame); `None` for a ray parallel to it.
pub(crate) fn ray_plane_barycentrics(
    v: &[Vector3<f64>; 3],
    ray: &Vector3<f64>,
) -> Option<[f64; 3]> {
    let (e1, e2) = (v[1] - v[0], v[2] - v[0]);
    let p = ray.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let o = -v[0];
    let b1 = o.dot(&p) / det;
    let b2 = ray.dot(&o.cross(&e1)) / det;
    Some([1.0 - b1 - b2, b1, b2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_barycentrics_rebuild_the_point_the_ray_meets_inside_or_outside() {
        let v = [
            Vector3::new(-1.0, -1.0, 10.0),
            Vector3::new(2.0, -1.0, 12.0),
            Vector3::new(0.0, 3.0, 11.0),
        ];
        // a point of the plane inside the triangle, and one outside it (no inside test)
        for w in [[0.2, 0.3, 0.5], [1.4, -0.6, 0.2]] {
            let x = v[0] * w[0] + v[1] * w[1] + v[2] * w[2];
            let b = ray_plane_barycentrics(&v, &(x / x.z)).unwrap();
            for c in 0..3 {
                assert!((b[c] - w[c]).abs() < 1e-12, "{b:?} vs {w:?}");
            }
        }
        // a ray parallel to the plane z = 5
        let flat = [
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(1.0, 0.0, 5.0),
            Vector3::new(0.0, 1.0, 5.0),
        ];
        assert!(ray_plane_barycentrics(&flat, &Vector3::new(1.0, 0.0, 0.0)).is_none());
    }
}
