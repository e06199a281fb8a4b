//! Whether a pose may be shown as right (issue 27): in AR surgery a wrong overlay is worse than
//! none. One job per file:
//!
//! - `signals`: what the estimate says about its own quality (silhouette agreement, apparent
//!   size, inliers, reprojection error, spread, score margin, the locator's confidence, the view
//!   against the prior);
//! - `checks`: physical plausibility that needs no data (working range, in front of the camera,
//!   apparent size, view direction);
//! - `calibration`: the logistic model of "right" stored in the model's metadata;
//! - `decision`: the checks and the calibrated probability against the model's threshold.

mod calibration;
mod checks;
mod decision;
mod signals;
mod working_range;

pub use calibration::{TRUST_KEY, TrustCalibration};
pub use checks::{DEFAULT_WORKING_RANGE_MM, PRIOR_SIGMAS, SIZE_TOLERANCE, physical_reasons};
pub use decision::{NO_CALIBRATION, Trust};
pub use signals::{FEATURES, SignalInputs, Signals, centroid_depth, measure};
pub use working_range::working_range_of_camera_file;
