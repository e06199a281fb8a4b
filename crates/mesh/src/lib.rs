//! Triangle meshes for incusreg.
//!
//! A [`Mesh`] holds f64 vertex positions (millimetres, in the frame of the file they came from)
//! and u32 triangles. Readers cover Wavefront OBJ, PLY (ASCII and binary), the binary
//! Vanderbilt `.mesh` format, STL (binary and ASCII, corners welded) and legacy VTK polydata
//! (what 3D Slicer writes); writers cover OBJ, PLY, binary STL and ASCII VTK. [`read_mesh`] / [`write_mesh`] choose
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
pub mod shared_data;
pub mod stl;
mod summary;
pub mod topology;
pub mod vanderbilt;
pub mod vtk;

pub use error::MeshError;
pub use io::{MeshFormat, parse_mesh, read_mesh, write_mesh};
pub use mesh::{MAX_COORDINATE_MM, Mesh, check_vertex};
pub use shared_data::{shared_data_dir, shared_data_path};
pub use summary::MeshSummary;
pub use topology::Topology;
