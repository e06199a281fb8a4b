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

pub use camera::Intrinsics;
pub use epnp::epnp;
pub use error::PnpError;
pub use lm::{LmOptions, LmResult, RobustLoss, refine_lm};
pub use metrics::{PoseErrors, pose_errors};
pub use pose::{Pose, read_pose};
pub use solve::{PnpOptions, PnpResult, solve_pnp};
