//! `incusreg convert IN OUT`: any readable mesh format to OBJ, PLY, STL or VTK.

use std::path::PathBuf;

use super::common::write_mesh;
use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// Input mesh (.obj, .ply, .stl, .vtk or .mesh).
    pub input: PathBuf,
    /// Output mesh (.obj, .ply, .stl or .vtk; PLY keeps per-vertex colours and normals, STL
    /// rounds to f32 and stores triangles alone, so the vertex order, and with it atlas
    /// correspondence, does not survive it: read back, such a mesh is fitted again, or refused
    /// with --no-fit).
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<(), CliError> {
    let mesh = incusreg_mesh::read_mesh(&args.input).map_err(CliError::input)?;
    write_mesh(&args.output, &mesh)?;
    println!(
        "wrote {} ({} vertices, {} triangles)",
        args.output.display(),
        mesh.num_vertices(),
        mesh.num_triangles()
    );
    Ok(())
}
