use std::path::{Path, PathBuf};

/// What can go wrong; `Input` is bad input (a file or request that cannot be used, exit 2 at the
/// command line, 4xx from the server), the rest failures at run time.
#[derive(Debug, thiserror::Error)]
pub enum AnnotateError {
    #[error("{0}")]
    Input(String),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Runtime(String),
}

impl AnnotateError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        AnnotateError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub fn is_input(&self) -> bool {
        matches!(self, AnnotateError::Input(_))
    }
}
