//! Triangle meshes for incusreg.
//!
//! A [`Mesh`] holds f64 vertex positions (millimetres, in the frame of the file they came from)
//! and u32 triangles. Readers cover Wavefront OBJ, PLY (ASCII and binary little-endian) and the
//! binary Vanderbilt `.mesh` format; writers cover OBJ and PLY.

mod error;
mod mesh;
pub mod shapes;

pub use error::MeshError;
pub use mesh::Mesh;
