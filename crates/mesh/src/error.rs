use std::path::PathBuf;

/// Everything that can go wrong reading, writing or validating a mesh.
///
/// Every variant is the caller's input being wrong except [`MeshError::Io`] on write, so the CLI
/// maps these to exit code 2.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: unknown mesh extension (expected .obj, .ply or .mesh)")]
    UnknownFormat { path: PathBuf },
    #[error("vertex {index} has a non-finite coordinate")]
    NonFiniteVertex { index: usize },
    #[error("triangle {triangle} refers to vertex {vertex}, but the mesh has {num_vertices} vertices")]
    IndexOutOfRange {
        triangle: usize,
        vertex: i64,
        num_vertices: usize,
    },
    #[error("the mesh has no triangles")]
    Empty,
    #[error("{0}")]
    Invalid(String),
}

impl MeshError {
    /// Prefix a path-less validation error with the file it came from.
    pub fn in_file(self, path: impl Into<PathBuf>) -> MeshError {
        match self {
            e @ (MeshError::Io { .. } | MeshError::Parse { .. } | MeshError::UnknownFormat { .. }) => e,
            other => MeshError::Parse {
                path: path.into(),
                message: other.to_string(),
            },
        }
    }
}
