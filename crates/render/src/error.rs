use std::path::PathBuf;

/// Everything the renderer rejects. All variants but [`RenderError::Io`] and
/// [`RenderError::Image`] on write are the caller's input being wrong (exit code 2 in the CLI).
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("the image size must be positive, got {width}×{height}")]
    EmptyImage { width: u32, height: u32 },
    #[error("the region of interest {width}×{height} is empty")]
    EmptyRoi { width: u32, height: u32 },
    #[error(
        "the region of interest x={x} y={y} {width}×{height} is not inside the {image_width}×{image_height} image"
    )]
    RoiOutside {
        x: u32,
        y: u32,
        width: u32,
        height: u32,
        image_width: u32,
        image_height: u32,
    },
    #[error("invalid camera: {0}")]
    Camera(String),
    #[error("mesh {mesh}: the pose has non-finite entries")]
    NonFinitePose { mesh: usize },
    #[error("mesh {mesh}: vertex {vertex} has a non-finite coordinate")]
    NonFiniteVertex { mesh: usize, vertex: usize },
    #[error(
        "mesh {mesh}: triangle {triangle} refers to vertex {vertex}, but the mesh has {num_vertices} vertices"
    )]
    IndexOutOfRange {
        mesh: usize,
        triangle: usize,
        vertex: u32,
        num_vertices: usize,
    },
    #[error(
        "mesh {mesh}: {got} attribute values do not fill {num_vertices} vertices × {channels} channels"
    )]
    AttributeLength {
        mesh: usize,
        got: usize,
        num_vertices: usize,
        channels: usize,
    },
    #[error("mesh {mesh}: attributes have {got} channels, but mesh {first} has {expected}")]
    AttributeChannels {
        mesh: usize,
        got: usize,
        first: usize,
        expected: usize,
    },
    #[error("{0}")]
    InvalidInput(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Image { path: PathBuf, message: String },
}

impl RenderError {
    /// Whether the error is a failure of the operating system rather than bad input.
    pub fn is_io(&self) -> bool {
        matches!(self, RenderError::Io { .. })
    }
}
