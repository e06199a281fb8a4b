//! CPU rasterizer: coordinate-map images, visibility and AR overlays.
//!
//! - [`render`]: meshes with per-mesh poses and optional per-vertex attributes, seen by a pinhole
//!   camera ([`incusreg_pnp::Intrinsics`]), into the full image or a crop window ([`Roi`]): per
//!   pixel coverage, mesh and triangle ids, depth, perspective-correct barycentric coordinates and
//!   interpolated attributes, z-buffered across meshes.
//! - [`coordmap`]: the (μ, ν) latitude / longitude image of a mapped mesh (the paper's "GT colour
//!   mask") and its lossless 16-bit PNG / `.npy` encodings and 8-bit preview.
//! - [`overlay`]: shaded meshes and 3D polylines drawn over a microscope frame.
//! - [`ar`]: the AR overlay of a registered frame (ossicles, anatomy, trajectory) in the project's
//!   one style.
//!
//! Pixel convention (as in `incusreg_pnp`): pixel (column i, row j) covers `[i, i+1) × [j, j+1)` in
//! continuous coordinates `u = fx x/z + cx`, so its centre, where coverage is sampled, is at
//! `(i + 0.5, j + 0.5)`.

pub mod ar;
pub mod banner;
pub mod coordmap;
mod error;
mod facing;
mod npy;
pub mod overlay;
mod raster;

pub use error::RenderError;
pub use raster::{
    AttributeValues, Attributes, Hit, MAX_ATTRIBUTE_VALUES, MAX_PIXELS, MAX_SIDE, PosedScene,
    Render, RenderOptions, Roi, SceneMesh, Z_NEAR, check_pixels, render, render_into, render_posed,
    render_posed_into,
};
