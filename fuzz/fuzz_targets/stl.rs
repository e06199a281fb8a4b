#![no_main]
//! The STL reader (binary and ASCII: the seeds hold both, and binary files whose header starts
//! with "solid") on arbitrary bytes (see incusreg_fuzz::mesh_checks::check_mesh).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    incusreg_fuzz::mesh_checks::check_mesh(incusreg_mesh::parse_mesh(data, incusreg_mesh::MeshFormat::Stl));
});
