//! Reading and writing by file extension.

use std::path::Path;

use crate::{Mesh, MeshError, obj, ply, stl, vanderbilt, vtk};

/// The mesh formats, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    Obj,
    Ply,
    Vanderbilt,
    /// STL, binary or ASCII (read: corners welded; written binary).
    Stl,
    /// Legacy VTK polydata (read: ASCII or binary; written ASCII).
    Vtk,
}

impl MeshFormat {
    /// The format of `path` from its extension (case-insensitive): `.obj`, `.ply`, `.mesh`,
    /// `.stl`, `.vtk`.
    pub fn from_path(path: &Path) -> Result<MeshFormat, MeshError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("obj") => Ok(MeshFormat::Obj),
            Some("ply") => Ok(MeshFormat::Ply),
            Some("mesh") => Ok(MeshFormat::Vanderbilt),
            Some("stl") => Ok(MeshFormat::Stl),
            Some("vtk") => Ok(MeshFormat::Vtk),
            _ => Err(MeshError::UnknownFormat {
                path: path.to_path_buf(),
            }),
        }
    }
}

/// Parse mesh bytes in a known format (errors without a path).
pub fn parse_mesh(bytes: &[u8], format: MeshFormat) -> Result<Mesh, MeshError> {
    match format {
        MeshFormat::Obj => obj::parse_obj(bytes),
        MeshFormat::Ply => ply::parse_ply(bytes),
        MeshFormat::Vanderbilt => vanderbilt::parse_vanderbilt(bytes).map(|(_, m)| m),
        MeshFormat::Stl => stl::parse_stl(bytes),
        MeshFormat::Vtk => vtk::parse_vtk(bytes),
    }
}

/// Read a mesh, choosing the reader by extension (`.obj`, `.ply`, `.mesh`, `.stl`, `.vtk`, any
/// case). Every error names the file.
pub fn read_mesh(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let format = MeshFormat::from_path(path)?;
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    if bytes.is_empty() {
        return Err(MeshError::Invalid("the file is empty".into()).in_file(path));
    }
    parse_mesh(&bytes, format).map_err(|e| e.in_file(path))
}

/// Write a mesh as OBJ, PLY (binary little-endian, with per-vertex colours and normals when
/// the mesh has them), binary STL or ASCII VTK, choosing by extension. `.mesh` is read-only.
pub fn write_mesh(path: impl AsRef<Path>, mesh: &Mesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    match MeshFormat::from_path(path)? {
        MeshFormat::Obj => obj::write_obj(path, mesh),
        MeshFormat::Ply => ply::write_ply(path, mesh),
        MeshFormat::Stl => stl::write_stl(path, mesh),
        MeshFormat::Vtk => vtk::write_vtk(path, mesh),
        MeshFormat::Vanderbilt => Err(MeshError::Invalid(
            "writing the .mesh format is not supported (write .obj, .ply, .stl or .vtk)".into(),
        )
        .in_file(path)),
    }
}
