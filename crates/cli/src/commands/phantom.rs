//! `incusreg phantom OUT`: write the procedural ossicles phantom (a built-in example mesh for the
//! demo and for trying the tool without patient data).

use std::path::PathBuf;

use incusreg_mesh::shapes;

use super::common::write_mesh;
use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Output mesh (.obj, .ply, .stl or .vtk).
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<(), CliError> {
    let mesh = shapes::ossicles_phantom();
    write_mesh(&args.output, &mesh)?;
    println!(
        "wrote {} (ossicles phantom: {} vertices, {} triangles, mm)",
        args.output.display(),
        mesh.num_vertices(),
        mesh.num_triangles()
    );
    Ok(())
}
