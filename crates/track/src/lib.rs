//! Follow the incus through a video (`incusreg track`, the Python `Tracker`).
//!
//! Per-frame estimation (`incusreg pose`) treats every frame as a new problem; a video's
//! strongest cue is the last pose. The [`Tracker`] acquires the incus with the pose pipeline in
//! its accuracy mode (test-time augmentation, thorough render-and-compare refinement) on the
//! first frame or after a loss, then follows it: a constant-velocity prediction on the pose
//! (`filter`, an error-state Kalman filter), the network's crop around the predicted incus
//! (`window`, no locator), one network run, robust PnP and a fit seeded by the prediction
//! (`seeded`), the fast refinement among them, and the loss decision (`lost`) on the frame's
//! quality figures and the filter's innovation. Each frame's JSON entry is the pose command's
//! with `"tracking": "acquired" | "tracked" | "reacquired" | "lost"` (`frame`).
//!
//! Frames stream: the tracker holds the filter's state and one box, nothing per frame.

mod filter;
mod frame;
mod lost;
mod options;
mod region;
mod seeded;
mod tracker;
mod window;

pub use filter::{FilterOptions, Innovation, Measurement, PoseFilter};
pub use frame::{TrackState, TrackedFrame};
pub use lost::{LostOptions, lost_reason};
pub use options::{Reacquire, TrackerOptions, network_threads, refines_tracked_frames};
pub use region::RegionTracking;
pub use seeded::seeded_pnp;
pub use tracker::{Start, Tracker};
pub use window::{predicted_box, projected_box};
