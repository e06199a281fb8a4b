//! Triangle quality: degenerate triangles and the share of obtuse ones.
//!
//! Obtuse triangles matter to fast marching on meshes: the update across an obtuse angle is not
//! monotone without unfolding (Kimmel & Sethian 1998, §4), so the geodesic code needs to know how
//! many there are (about 24 % on the ossicles).

use crate::Mesh;

/// Twice the area is at most this fraction of the longest edge squared (a height below
/// 1e-12 of the longest side): zero area up to rounding.
pub const DEGENERATE_RELATIVE_AREA: f64 = 1e-12;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Area of triangle `t`.
pub fn triangle_area(mesh: &Mesh, t: usize) -> f64 {
    let [a, b, c] = mesh.triangle_corners(t);
    let n = cross(sub(b, a), sub(c, a));
    0.5 * dot(n, n).sqrt()
}

/// Total surface area.
pub fn surface_area(mesh: &Mesh) -> f64 {
    (0..mesh.num_triangles())
        .map(|t| triangle_area(mesh, t))
        .sum()
}

/// Whether triangle `t` has a repeated vertex index or (numerically) zero area.
pub fn is_degenerate(mesh: &Mesh, t: usize) -> bool {
    let [i, j, k] = mesh.triangles[t];
    if i == j || j == k || k == i {
        return true;
    }
    let [a, b, c] = mesh.triangle_corners(t);
    let (ab, bc, ca) = (sub(b, a), sub(c, b), sub(a, c));
    let longest = dot(ab, ab).max(dot(bc, bc)).max(dot(ca, ca));
    let n = cross(ab, sub(c, a));
    dot(n, n).sqrt() <= DEGENERATE_RELATIVE_AREA * longest
}

/// Indices of the degenerate triangles (see [`is_degenerate`]).
pub fn degenerate_triangles(mesh: &Mesh) -> Vec<usize> {
    (0..mesh.num_triangles())
        .filter(|&t| is_degenerate(mesh, t))
        .collect()
}

/// Whether triangle `t` has an angle above 90° (a negative dot product at some corner).
pub fn is_obtuse(mesh: &Mesh, t: usize) -> bool {
    let [a, b, c] = mesh.triangle_corners(t);
    dot(sub(b, a), sub(c, a)) < 0.0
        || dot(sub(a, b), sub(c, b)) < 0.0
        || dot(sub(a, c), sub(b, c)) < 0.0
}

/// Fraction of the non-degenerate triangles that are obtuse; 0 when there are none.
pub fn obtuse_fraction(mesh: &Mesh) -> f64 {
    let (mut obtuse, mut total) = (0usize, 0usize);
    for t in 0..mesh.num_triangles() {
        if is_degenerate(mesh, t) {
            continue;
        }
        total += 1;
        obtuse += is_obtuse(mesh, t) as usize;
    }
    if total == 0 {
        0.0
    } else {
        obtuse as f64 / total as f64
    }
}
