//! Replays the kept fuzz inputs (`tests/fuzz_regressions/<target>/*`: crashes the fuzz targets
//! found, and the inputs of issue 32's external campaign) through the readers, held to exactly
//! the fuzz targets' invariants (`fuzz/src/mesh_checks.rs`, included here by path).

use incusreg_mesh::{MeshFormat, parse_mesh};

#[path = "../../../fuzz/src/kept.rs"]
mod kept;
#[path = "../../../fuzz/src/mesh_checks.rs"]
mod mesh_checks;

#[test]
fn kept_inputs_hold_the_fuzz_invariants() {
    for (target, format) in [
        ("obj", MeshFormat::Obj),
        ("ply", MeshFormat::Ply),
        ("vanderbilt", MeshFormat::Vanderbilt),
        ("vtk", MeshFormat::Vtk),
    ] {
        for path in kept::kept(env!("CARGO_MANIFEST_DIR"), target) {
            let bytes = std::fs::read(&path).unwrap();
            eprintln!("{}", path.display());
            mesh_checks::check_mesh(parse_mesh(&bytes, format));
        }
    }
}
