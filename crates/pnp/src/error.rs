use std::path::PathBuf;

/// Errors of the camera / pose types and of the PnP solvers.
#[derive(Debug, thiserror::Error)]
pub enum PnpError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    #[error("invalid pose: {0}")]
    InvalidPose(String),
    #[error("need at least {needed} correspondences, got {got}")]
    TooFewPoints { needed: usize, got: usize },
    #[error("{0}")]
    InvalidInput(String),
    #[error("degenerate point configuration: {0}")]
    Degenerate(String),
    #[error("no pose found: {0}")]
    NoSolution(String),
}
