//! Making the winding of a mesh consistent and outward.
//!
//! The shared ossicles meshes were built with a reflection, so their winding differs from file
//! to file (README, "Meshes"); code that needs outward normals (shading, back-face tests) calls
//! [`orient_outward`] instead of trusting the file.

use crate::{Mesh, Topology};

/// Signed volume enclosed by the triangles of `faces`, Σ a · (b × c) / 6 (divergence theorem):
/// positive when a closed surface is wound with outward normals.
pub fn signed_volume(mesh: &Mesh, faces: impl IntoIterator<Item = usize>) -> f64 {
    faces
        .into_iter()
        .map(|t| {
            let [a, b, c] = mesh.triangle_corners(t);
            let bxc = [
                b[1] * c[2] - b[2] * c[1],
                b[2] * c[0] - b[0] * c[2],
                b[0] * c[1] - b[1] * c[0],
            ];
            (a[0] * bxc[0] + a[1] * bxc[1] + a[2] * bxc[2]) / 6.0
        })
        .sum()
}

/// Rewind the triangles so that each component is consistently oriented and, when it is
/// closed, encloses a positive volume (outward normals). Returns `false`, leaving the mesh
/// unchanged, when some component is non-orientable or has a non-manifold edge.
pub fn orient_outward(mesh: &mut Mesh) -> bool {
    let topo = Topology::new(mesh);
    let Some(flip) = topo.orientation() else {
        return false;
    };
    for (t, f) in mesh.triangles.iter_mut().zip(&flip) {
        if *f {
            t.swap(1, 2);
        }
    }
    for c in Topology::new(mesh).components() {
        if c.closed && signed_volume(mesh, c.faces.iter().map(|&f| f as usize)) < 0.0 {
            for &f in &c.faces {
                mesh.triangles[f as usize].swap(1, 2);
            }
        }
    }
    true
}
