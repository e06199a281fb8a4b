//! Fast marching geodesics on triangle meshes, geodesic paths and the (μ, ν) coordinate map.
//!
//! - [`FastMarching`]: distances from vertices or points inside triangles (Kimmel & Sethian 1998,
//!   with the obtuse-angle unfolding), unreachable vertices reported as such.
//! - [`trace_path`]: the shortest path from a vertex back to the sources along −∇U, as a polyline
//!   across faces.
//! - [`coordinate_map`]: the paper's latitude μ = dα / (dα + dβ) and longitude ν = dl / (dl + dr)
//!   on the whole surface (cut open along the prime meridian) or on a region.

// `!(x > 0.0)` is deliberate throughout: it is also true for NaN, which sends degenerate geometry
// to the safe branch (edge updates, skipped faces) instead of through an arithmetic path.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod coordmap;
mod cut;
mod error;
mod fmm;
mod path;
pub mod topology;

pub use coordmap::{
    CoordinateMap, LongitudeSides, PoleSource, Region, coordinate_map, geodesic_diameter,
};
pub use cut::{CutSurface, cut_along};
pub use error::GeodesicError;
pub use fmm::{Distances, FastMarching, FrontModel, Source, great_circle};
pub use path::{SurfacePath, SurfacePoint, trace_path};
