use std::path::PathBuf;

/// Errors of the inference crate.
///
/// [`InferError::is_input`] tells the CLI which are the caller's bad input (exit 2) and which are
/// failures at run time (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// No ONNX Runtime shared library was found or it could not be loaded.
    #[error("{0}")]
    Runtime(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A model file (or the built-in model) is missing, corrupt, or breaks the model contract.
    #[error("{origin}: {message}")]
    Model { origin: String, message: String },
    /// An atlas map file is unreadable or inconsistent.
    #[error("{origin}: {message}")]
    Map { origin: String, message: String },
    /// An argument (frame, mask, bbox, mesh, camera) is unusable.
    #[error("{0}")]
    InvalidInput(String),
    /// An option's value lies outside its range. `option` is its name as the Python binding's
    /// keyword; the CLI's flag is the same name with dashes.
    #[error("{option} {value}: expected {expected}")]
    InvalidOption {
        option: &'static str,
        value: String,
        expected: &'static str,
    },
    /// An option that only the refinement uses was given with refinement off (`option`: as in
    /// [`InferError::InvalidOption`]).
    #[error("{option} needs refinement ({why})")]
    NeedsRefinement {
        option: &'static str,
        why: &'static str,
    },
    /// The build has no built-in model or map of this kind; the option `option` (as in
    /// [`InferError::InvalidOption`]) gives a file instead.
    #[error("no built-in {what} in this build")]
    MissingBuiltin {
        what: &'static str,
        option: &'static str,
    },
    /// ONNX Runtime failed while running a valid model.
    #[error("onnxruntime: {0}")]
    Inference(String),
    /// The atlas fit of a patient's mesh ran but was refused by its checks, or its cache could
    /// not be written (a usable mesh, a failed run).
    #[error("{0}")]
    Fit(String),
}

impl InferError {
    /// Whether the error is the caller's input (exit 2) rather than a failure at run time (exit 1).
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            InferError::Io { .. }
                | InferError::Model { .. }
                | InferError::Map { .. }
                | InferError::InvalidInput(_)
                | InferError::InvalidOption { .. }
                | InferError::NeedsRefinement { .. }
                | InferError::MissingBuiltin { .. }
        )
    }

    pub(crate) fn model(origin: &str, message: impl std::fmt::Display) -> Self {
        InferError::Model {
            origin: origin.to_string(),
            message: message.to_string(),
        }
    }

    pub(crate) fn map(origin: &str, message: impl std::fmt::Display) -> Self {
        InferError::Map {
            origin: origin.to_string(),
            message: message.to_string(),
        }
    }
}

// The one quoting rule of every message (the readers below this crate use it too).
pub use incusreg_io::{QUOTED_MAX_CHARS, quoted, shown};
