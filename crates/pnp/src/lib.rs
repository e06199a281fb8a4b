//! Camera model, rigid poses, PnP (EPnP + Levenberg–Marquardt + RANSAC) and pose metrics.
//!
//! Conventions (OpenCV): camera axes x right, y down, z forward; a pose maps object (CT) points
//! to the camera, `X_cam = R X_obj + t`, in millimetres. Image coordinates are continuous pixel
//! coordinates `u = fx x/z + cx`, `v = fy y/z + cy` in which pixel (column i, row j) covers
//! `[i, i+1) × [j, j+1)`, so its centre is at `(i + 0.5, j + 0.5)`. With this convention
//! `cx = width / 2` puts the optical axis at the image centre, as in the shared cases' camera.

mod camera;
pub mod epnp;
mod error;
pub mod lm;
pub mod metrics;
mod mirror;
mod pose;
pub mod ransac;
mod solve;

/// Iteration cap of every iterative decomposition (SVD, symmetric eigen) in this crate.
/// nalgebra's plain `svd()` / `SymmetricEigen::new` iterate until convergence, which a matrix
/// holding an infinity or NaN never reaches: a camera with a principal point of 1e308 made EPnP's
/// SVD spin for minutes. A 12×12 decomposition converges in well under 100 sweeps.
pub const MAX_DECOMPOSITION_ITERATIONS: usize = 10_000;

pub use camera::Intrinsics;
pub use epnp::epnp;
pub use error::PnpError;
pub use lm::{LmOptions, LmResult, RobustLoss, refine_lm};
pub use metrics::{PoseErrors, pose_errors};
pub use pose::{
    Pose, PoseEntry, nearest_rotation, read_pose, read_pose_arg, read_pose_entry, read_pose_keyed,
};
pub use solve::{
    MAX_NORMALISED_COORDINATE, MAX_OBJECT_COORDINATE, PnpOptions, PnpResult, solve_pnp,
};
