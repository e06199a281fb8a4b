/// Errors of the evaluation: a case folder missing a file or holding a bad one (bad input), or a
/// failure to write the report.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("case {case}: {message}")]
    Case { case: String, message: String },
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Io(String),
}
