//! Replays the kept fuzz inputs (`tests/fuzz_regressions/<target>/*`: crashes the fuzz targets
//! found, and the inputs of issue 32's external campaign) through the readers, held to exactly
//! the fuzz targets' invariants (`fuzz/src/mesh_checks.rs`, included here by path).

use std::path::{Path, PathBuf};

use incusreg_mesh::{MeshFormat, parse_mesh};

#[path = "../../../fuzz/src/mesh_checks.rs"]
mod mesh_checks;

fn kept(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_regressions")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no kept inputs in {}", dir.display());
    files
}

#[test]
fn kept_inputs_hold_the_fuzz_invariants() {
    for (target, format) in [
        ("obj", MeshFormat::Obj),
        ("ply", MeshFormat::Ply),
        ("vanderbilt", MeshFormat::Vanderbilt),
        ("vtk", MeshFormat::Vtk),
    ] {
        for path in kept(target) {
            let bytes = std::fs::read(&path).unwrap();
            eprintln!("{}", path.display());
            mesh_checks::check_mesh(parse_mesh(&bytes, format));
        }
    }
}
