/// Errors of the sequence generator: a bad case folder or argument (bad input), or a failure to
/// write the sequence.
#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    #[error("{}: {message}", .path.display())]
    Input {
        path: std::path::PathBuf,
        message: String,
    },
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Case(#[from] incusreg_eval::EvalError),
    #[error(transparent)]
    Video(#[from] incusreg_video::VideoError),
    #[error("{}: cannot write ({message})", .path.display())]
    Write {
        path: std::path::PathBuf,
        message: String,
    },
}

impl SequenceError {
    /// True when the input is at fault (exit 2); false for failures writing (exit 1).
    pub fn is_bad_input(&self) -> bool {
        match self {
            SequenceError::Input { .. } | SequenceError::Invalid(_) => true,
            SequenceError::Case(e) => !matches!(e, incusreg_eval::EvalError::Io(_)),
            SequenceError::Video(e) => e.is_bad_input(),
            SequenceError::Write { .. } => false,
        }
    }
}
