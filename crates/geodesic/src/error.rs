/// Everything that can go wrong computing geodesics or the coordinate map.
///
/// Every variant is the caller's input being wrong (a bad mesh, index or region), so the CLI maps
/// all of them to exit code 2.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeodesicError {
    #[error("the mesh is empty (no vertices or no triangles)")]
    EmptyMesh,
    #[error("vertex {index} has a non-finite coordinate")]
    NonFiniteVertex { index: usize },
    /// Printed in 4 significant digits so that a 300-digit coordinate gives a short message; the
    /// wording is the mesh readers' (`incusreg_mesh::MeshError::VertexOutOfRange`).
    #[error(
        "vertex {index} has a coordinate of {coordinate:.3e} mm, beyond the ±{max} mm (10 m) a mesh in millimetres can hold",
        max = incusreg_mesh::MAX_COORDINATE_MM
    )]
    VertexOutOfRange { index: usize, coordinate: f64 },
    #[error(
        "triangle {triangle} refers to vertex {vertex}, but the mesh has {num_vertices} vertices"
    )]
    TriangleIndexOutOfRange {
        triangle: usize,
        vertex: u32,
        num_vertices: usize,
    },
    #[error("{what} {index} is out of range (the mesh has {count} {unit})")]
    IndexOutOfRange {
        what: &'static str,
        index: i64,
        count: usize,
        unit: &'static str,
    },
    #[error(
        "source point in triangle {triangle} has invalid barycentric coordinates {bary:?} (expected finite, non-negative weights with a positive sum)"
    )]
    BadBarycentric { triangle: u32, bary: [f64; 3] },
    #[error("no sources given")]
    NoSources,
    #[error("the north and south poles are the same vertex ({0})")]
    EqualPoles(u32),
    #[error("the poles {north} and {south} lie in different connected components")]
    PolesDisconnected { north: u32, south: u32 },
    #[error("triangle {triangle} has zero area")]
    ZeroAreaTriangle { triangle: usize },
    #[error("edge ({a}, {b}) is shared by {count} triangles (the mesh is not manifold)")]
    NonManifoldEdge { a: u32, b: u32, count: usize },
    #[error("triangle {triangle} repeats a vertex")]
    RepeatedVertex { triangle: usize },
    #[error("the mesh is not orientable")]
    NonOrientable,
    #[error("the region is empty")]
    EmptyRegion,
    #[error("the region does not contain the {which} pole (vertex {vertex})")]
    PoleOutsideRegion { which: &'static str, vertex: u32 },
    #[error("{0}")]
    Region(String),
    #[error("geodesic path tracing failed: {0}")]
    Path(String),
}
