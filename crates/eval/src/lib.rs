//! Evaluation on cases with ground truth: the paper's pose errors, BOP metrics, coordinate-map
//! errors and target (anatomy) errors, summarised as JSON, Markdown and a box plot.

mod case;
mod error;
pub mod evaluate;
pub mod oracle;
pub mod plot;
pub mod report;
pub mod reviews;
pub mod stats;
pub mod trust;

pub use case::Case;
pub use error::EvalError;
pub use plot::{ErrorGroup, box_plot};
pub use stats::Summary;
