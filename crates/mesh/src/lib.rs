//! Triangle meshes for incusreg.
//!
//! A [`Mesh`] holds f64 vertex positions (millimetres, in the frame of the file they came from)
//! and u32 triangles. Readers cover Wavefront OBJ, PLY (ASCII and binary) and the binary
//! Vanderbilt `.mesh` format; writers cover OBJ and PLY. [`read_mesh`] / [`write_mesh`] choose
//! by extension. [`Topology`] gives adjacency, components, boundaries, genus and manifoldness;
//! [`quality`] gives triangle-quality figures; [`MeshSummary`] collects what `mesh-info` prints;
//! [`orient::orient_outward`] fixes winding; [`shapes`] builds procedural meshes (icosphere, torus, the ossicles phantom).

mod error;
mod io;
pub mod marching;
mod mesh;
pub mod obj;
pub mod orient;
pub mod ply;
pub mod quality;
pub mod shapes;
mod summary;
pub mod topology;
pub mod vanderbilt;

pub use error::MeshError;
pub use io::{MeshFormat, parse_mesh, read_mesh, write_mesh};
pub use mesh::{MAX_COORDINATE_MM, Mesh, check_vertex};
pub use summary::MeshSummary;
pub use topology::Topology;
