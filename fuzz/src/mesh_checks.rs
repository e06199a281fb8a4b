//! The mesh readers' fuzz invariants. Shared by the fuzz targets `obj`, `ply`, `vanderbilt`, `stl`, `vtk` and
//! by `crates/mesh/tests/fuzz_regressions.rs` (included there by path, so the kept inputs are
//! held to exactly what the fuzzer asserts).

use incusreg_mesh::{MAX_COORDINATE_MM, Mesh, MeshError, MeshSummary};

/// A refused mesh gets a one-line message; a parsed one is valid, its coordinates finite and
/// within ±`MAX_COORDINATE_MM`, and `mesh-info`'s figures finite.
pub fn check_mesh(parsed: Result<Mesh, MeshError>) {
    let mesh = match parsed {
        Ok(m) => m,
        Err(e) => {
            let message = e.to_string();
            assert!(
                !message.contains(['\n', '\r']),
                "multi-line error: {message:?}"
            );
            return;
        }
    };
    mesh.validate().expect("a parsed mesh is valid");
    assert!(!mesh.triangles.is_empty(), "a parsed mesh has triangles");
    for v in &mesh.vertices {
        assert!(
            v.iter()
                .all(|c| c.is_finite() && c.abs() <= MAX_COORDINATE_MM),
            "{v:?}"
        );
    }
    let s = MeshSummary::of(&mesh);
    assert!(
        s.surface_area.is_finite() && s.surface_area >= 0.0,
        "surface area {}",
        s.surface_area
    );
    assert!(
        (0.0..=1.0).contains(&s.obtuse_fraction),
        "{}",
        s.obtuse_fraction
    );
    let (lo, hi) = s.bounding_box.expect("a parsed mesh has vertices");
    assert!(lo.iter().chain(&hi).all(|c| c.is_finite()));
}
