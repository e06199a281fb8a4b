use std::path::{Path, PathBuf};

/// Everything that can go wrong reading, writing or validating a mesh.
///
/// Every variant is the caller's input being wrong except [`MeshError::Io`] on write, so the CLI
/// maps these to exit code 2. Errors found while parsing bytes carry no path; the file readers wrap
/// them in [`MeshError::File`] (via [`MeshError::in_file`]) so that the message names the file while
/// the typed cause stays reachable through [`MeshError::cause`].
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
    #[error("{path}: unknown mesh extension (expected .obj, .ply, .mesh, .stl or .vtk)")]
    UnknownFormat { path: PathBuf },
    #[error("vertex {index} has a non-finite coordinate")]
    NonFiniteVertex { index: usize },
    /// A coordinate beyond ±[`crate::MAX_COORDINATE_MM`] (printed in 4 significant digits, so
    /// a 300-digit number in the file gives a short message).
    #[error(
        "vertex {index} has a coordinate of {coordinate:.3e} mm, beyond the ±{max} mm (10 m) a mesh in millimetres can hold",
        max = crate::MAX_COORDINATE_MM
    )]
    VertexOutOfRange { index: usize, coordinate: f64 },
    #[error(
        "triangle {triangle} refers to vertex {vertex}, but the mesh has {num_vertices} vertices"
    )]
    IndexOutOfRange {
        triangle: usize,
        vertex: i64,
        num_vertices: usize,
    },
    #[error("the mesh has no triangles")]
    Empty,
    #[error("{0}")]
    Invalid(String),
    /// The data ends before what the header (or the syntax) promises.
    #[error("truncated: {what} needs {needed} bytes but only {available} remain")]
    Truncated {
        what: String,
        needed: u64,
        available: u64,
    },
    /// A required PLY property (e.g. vertex `x`) is absent from the header.
    #[error("PLY element '{element}' has no property '{property}'")]
    MissingProperty { element: String, property: String },
    /// A syntax error at a given line of a text format.
    #[error("line {line}: {message}")]
    Syntax { line: usize, message: String },
    /// A path-less error about the content of a given line of a text format (the typed cause
    /// stays reachable through [`MeshError::cause`]).
    #[error("line {line}: {source}")]
    AtLine {
        line: usize,
        #[source]
        source: Box<MeshError>,
    },
    /// Any of the path-less errors above, found while reading or writing `path`.
    #[error("{path}: {source}")]
    File {
        path: PathBuf,
        #[source]
        source: Box<MeshError>,
    },
}

impl MeshError {
    /// Prefix a path-less error with the file it came from (errors that already name a file are
    /// returned unchanged).
    pub fn in_file(self, path: impl Into<PathBuf>) -> MeshError {
        match self {
            e @ (MeshError::Io { .. }
            | MeshError::Parse { .. }
            | MeshError::UnknownFormat { .. }
            | MeshError::File { .. }) => e,
            other => MeshError::File {
                path: path.into(),
                source: Box::new(other),
            },
        }
    }

    /// Say which line of a text file a content error is about.
    pub fn at_line(self, line: usize) -> MeshError {
        MeshError::AtLine {
            line,
            source: Box::new(self),
        }
    }

    /// The underlying error, with any [`MeshError::File`] / [`MeshError::AtLine`] wrapping
    /// removed.
    pub fn cause(&self) -> &MeshError {
        match self {
            MeshError::File { source, .. } | MeshError::AtLine { source, .. } => source.cause(),
            other => other,
        }
    }

    /// The file this error is about, when it names one.
    pub fn path(&self) -> Option<&Path> {
        match self {
            MeshError::Io { path, .. }
            | MeshError::Parse { path, .. }
            | MeshError::UnknownFormat { path }
            | MeshError::File { path, .. } => Some(path),
            _ => None,
        }
    }

    /// Whether the error is a failure of the operating system (as opposed to bad content).
    pub fn is_io(&self) -> bool {
        matches!(self, MeshError::Io { .. })
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> MeshError {
        MeshError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
