/// Why a fit did not produce a mesh.
///
/// [`FitError::Input`] is the patient's mesh (or the template) being unusable — open,
/// non-manifold, in the wrong units, a single bone, empty: the caller should exit with code 2.
/// [`FitError::Rejected`] is a fit that ran but is not good enough to use (folded triangles,
/// too far from the surface), with the refused fit: exit code 1. Every message is one line.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{0}")]
    Input(String),
    /// The fit that was refused comes along for diagnosis (its report says where it failed);
    /// it is not to be used as a mesh in atlas correspondence.
    #[error("{message}")]
    Rejected {
        message: String,
        fit: Box<crate::Fit>,
    },
    #[error("{path}: {message}")]
    Io {
        path: std::path::PathBuf,
        message: String,
    },
}

impl FitError {
    /// Whether the input is at fault (exit 2) rather than the run (exit 1).
    pub fn is_input(&self) -> bool {
        matches!(self, FitError::Input(_))
    }
}
