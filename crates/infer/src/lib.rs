//! ONNX Runtime sessions, pre/post-processing, (μ, ν) → 3D decoding and the pose pipeline.
//!
//! A frame goes: downscale → locator network → mask → bbox → zoomed square crop of the
//! full-resolution frame → coordinate-map UNet → per pixel (visibility, μ, ν) → 3D point on the
//! patient's mesh by exact inversion of the per-vertex map → robust PnP → pose with quality
//! figures. The geometry of the crop and the model metadata follow docs/model_contract.md.

mod atlas_map;
mod bbox;
mod crop;
mod distance;
mod downscale;
mod error;
pub mod hypotheses;
mod invert;
mod mask;
mod model;
#[cfg(test)]
mod onnx_fixture;
mod pipeline;
mod plane_hit;
pub mod prior;
#[cfg(test)]
mod real_cases_tests;
pub mod recess;
pub mod refine;
pub mod region;
mod runtime;
pub mod score;
pub mod select;
mod sequence;
mod silhouette;
mod smooth;
pub mod synthetic;
pub mod trust;

pub use atlas_map::{AtlasMap, coordmap_id, fnv1a64};
pub use bbox::BBox;
pub use crop::Crop;
pub use downscale::downscale_area;
pub use error::{InferError, QUOTED_MAX_CHARS, quoted, shown};
/// The frame type of the pipeline (8-bit RGB), re-exported for the bindings.
pub use image::RgbImage;
pub use incusreg_fit::{FitOptions, Template as FitTemplate};
pub use invert::{Hit, UvInverter};
pub use mask::{Component, MASK_INSIDE_ABOVE, Mask};
pub use model::{ModelKind, ModelMeta, ModelSource, Network, SessionOptions, builtin};
pub use pipeline::{
    AtlasFit, Correspondences, Estimator, EstimatorOptions, EstimatorSettings, FrameEstimate,
    FrameProbe, Hint, Located, NotFound, Patient, PreparedPatient, PriorSource, RefineMode,
    Refinement, RegionStage, RegionSummary, Timings, cache_dir_of,
};
pub use runtime::{environment, find_library, library_available};
pub use sequence::{BoxFrom, BoxTracker, Sequence, SequenceFrame};
pub use smooth::PoseSmoother;
