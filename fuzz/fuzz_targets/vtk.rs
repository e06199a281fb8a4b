#![no_main]
//! The legacy VTK polydata reader (ASCII and BINARY; the pre-5 `POLYGONS n size` layout and the
//! 5.1 `OFFSETS`/`CONNECTIVITY` layout; strips, skipped sections: the seeds hold each) on
//! arbitrary bytes (see incusreg_fuzz::mesh_checks::check_mesh).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    incusreg_fuzz::mesh_checks::check_mesh(incusreg_mesh::parse_mesh(data, incusreg_mesh::MeshFormat::Vtk));
});
