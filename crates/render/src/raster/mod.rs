//! The rasterizer: meshes + poses + pinhole intrinsics → per-pixel visibility, depth,
//! barycentric coordinates and perspective-correct attributes.
//!
//! Two passes per band of rows, run in parallel with rayon:
//!
//! 1. **Coverage and z-buffer.** Every triangle is projected once; a pixel belongs to it when its
//!    centre `(i + 0.5, j + 0.5)` lies inside (the convention of `incusreg_pnp`). Edge functions
//!    (Pineda, "A parallel algorithm for polygon rasterization", SIGGRAPH 1988) are evaluated in
//!    f64 directly at each pixel centre (never accumulated), and each edge is always evaluated from
//!    its lower-numbered vertex to its higher-numbered one, so two triangles sharing an edge compute
//!    bit-identical values of opposite sign; with a top-left tie rule a pixel centre exactly on a
//!    shared edge goes to exactly one of them (no cracks, no double coverage). Orientation is taken
//!    from each triangle's projected signed area, so the winding of the file does not matter
//!    (the shared meshes' winding is inconsistent). The z-buffer holds `1/z`, which is affine in
//!    screen space (so it can be interpolated exactly as a plane), in f32: at 400–950 mm that
//!    separates surfaces ≥ 0.03–0.06 µm apart.
//! 2. **Resolve.** For each covered pixel the ray through its centre is intersected with its
//!    triangle in f64 camera coordinates (Möller & Trumbore, "Fast, minimum storage ray/triangle
//!    intersection", JGT 1997). The intersection's barycentric coordinates are the
//!    perspective-correct ones, its z is the depth, and attributes interpolated with them are exact
//!    for attributes affine over each triangle. Working in camera coordinates, not in the
//!    screen-space `1/z` that GPUs interpolate, keeps full precision at f = 50,000 px, where the
//!    depth varies by < 1 % over the object.
//!
//! Triangles crossing the near plane `z = Z_NEAR` are clipped in camera space before projection;
//! a mesh entirely behind the camera simply covers nothing.
//!
//! Triangles of a closed, manifold mesh lying entirely in front of the camera that face away
//! from it are skipped before setup (back-face culling with the orientation taken from the
//! topology, never from the file: see [`crate::facing`], which also shows that this leaves the
//! coverage unchanged); in a crop of the ossicles that is ~45 % of the candidate triangles.
//!
//! Windows below `PARALLEL_MIN_PIXELS` (the 64×64 training crops) take a one-band path on the
//! calling thread (callers parallelise over crops): a branch-free pass picks the triangles whose
//! bounding box holds a pixel centre of the window and that are not culled (four at a time in
//! AVX2), then they are set up four at a time (one per AVX2 lane) and rasterized at once, in
//! scene order, tiny ones four columns at a time in SIMD, and only those that won a pixel are
//! kept for the resolve. [`PosedScene`] poses and projects the meshes once for many windows. The
//! hot loops are also built for AVX2 and chosen at run time (see `avx2_dispatch`). Every path
//! gives bit-identical outputs: the same IEEE operations on the same operands in the same order
//! (`tests/fast_path_identity.rs` checks them against the renderer before these paths, which
//! did not cull; culling can only change which side of a closed surface wins a pixel where the
//! two sides' `1/z` round to a tie, at the silhouette).
//!
//! ## Where each step lives
//!
//! - this file: the entry points ([`render`], [`render_into`], [`render_posed`],
//!   [`render_posed_into`]) and the camera check;
//! - `input`: what a caller passes ([`Roi`], [`SceneMesh`], [`Attributes`], [`RenderOptions`]);
//!   `output`: what a render returns ([`Render`], [`Hit`]);
//! - `scene`: the mesh checks, the vertices posed and projected once, the per-triangle screen
//!   bounds and back-face signs ([`PosedScene`]), and a posed mesh seen through one window;
//! - `window`: one window from start to end: buffer reuse and clearing, the choice between the
//!   fused one-band path (`fused`) and the banded one, binning the triangles into bands and
//!   running the bands;
//! - `candidates`: the branch-free pass that picks the triangles whose box holds a pixel centre;
//! - `setup`: triangle setup (edge functions, the top-left rule, the `1/z` plane, near-plane
//!   clipping); `setup4`: the same for four triangles at a time in AVX2;
//! - `band`: a band of rows and its slices of the outputs; `coverage`: pass 1 for one setup;
//!   `narrow`: its branch-free four-column SIMD kernels for tiny triangles;
//! - `resolve`: pass 2 (perspective-correct barycentrics, ray / triangle intersection, depth and
//!   attributes);
//! - `dispatch`: the run-time choice of the AVX2 builds; `float`: the branch-free `floor`,
//!   `ceil`, min and max that the scalar and SIMD paths share, so that they decide alike.

mod band;
mod candidates;
mod coverage;
mod dispatch;
mod float;
mod fused;
mod input;
mod narrow;
mod output;
mod resolve;
mod scene;
mod setup;
#[cfg(target_arch = "x86_64")]
mod setup4;
#[cfg(test)]
pub(crate) mod tests;
mod window;

use incusreg_pnp::Intrinsics;

use crate::RenderError;

pub use input::{AttributeValues, Attributes, RenderOptions, Roi, SceneMesh};
pub use output::{Hit, Render};
pub use scene::PosedScene;
use window::{PARALLEL_MIN_PIXELS, rasterize_window};

/// The near clipping plane, mm in front of the camera centre. Nothing the microscope images is
/// closer than a micrometre; it only guards the projection against division by ~0.
pub const Z_NEAR: f64 = 1e-3;

/// Largest supported image side (pixel indices stay exact in i32 and f64).
pub const MAX_SIDE: u32 = 1 << 20;

/// The most pixels one render's window may have: 2²⁶ (8,192 × 8,192). A window's buffers take up
/// to 28 bytes a pixel (hit, depth, barycentric, three attributes), so this caps one render at
/// about 1.9 GB; checked before any buffer is made (a 2,147,483,647² camera asked for 928 GB and
/// aborted, a 1,000,000-px-wide one took 2.9 GB and 13 s before this limit).
pub const MAX_PIXELS: u64 = 1 << 26;

/// Render `meshes` seen by the camera `camera` (whose `width × height` is the full image) into the
/// window `roi` (the full image when `None`).
///
/// Errors on an empty image or window, a window not inside the image, invalid intrinsics, a
/// non-finite pose or vertex, an out-of-range triangle index and attribute arrays of the wrong
/// length; a mesh behind the camera or outside the window is not an error, it covers nothing.
pub fn render(
    meshes: &[SceneMesh<'_>],
    camera: &Intrinsics,
    roi: Option<Roi>,
    options: RenderOptions,
) -> Result<Render, RenderError> {
    let mut target = Render::empty(Roi::new(0, 0, 0, 0), 0, false);
    render_into(&mut target, meshes, camera, roi, options)?;
    Ok(target)
}

/// [`render`] into an existing result, reusing its buffers when the window size and outputs are
/// the same: only the rectangle the previous render touched is cleared, so re-rendering a video
/// frame costs the object's footprint, not the image's. On error `target` is left unchanged.
pub fn render_into(
    target: &mut Render,
    meshes: &[SceneMesh<'_>],
    camera: &Intrinsics,
    roi: Option<Roi>,
    options: RenderOptions,
) -> Result<(), RenderError> {
    check_camera(camera)?;
    let roi = roi.unwrap_or(Roi::full(camera.width, camera.height));
    roi.check_inside(camera.width, camera.height)?;
    check_pixels(roi.width, roi.height)?;
    let parallel = roi.len() >= PARALLEL_MIN_PIXELS && rayon::current_num_threads() > 1;
    // One window per pose: no per-triangle bounds (a single pass over the triangles culls as
    // cheaply as building them would).
    let posed = PosedScene::build(meshes, camera, options.attributes, parallel, false)?;
    check_attribute_values(roi, posed.channels)?;
    rasterize_window(target, &posed, roi, options);
    Ok(())
}

/// Render the window `roi` (the full image when `None`) of a [`PosedScene`]. Errors on an empty
/// window or one not inside the image.
pub fn render_posed(
    scene: &PosedScene<'_>,
    roi: Option<Roi>,
    options: RenderOptions,
) -> Result<Render, RenderError> {
    let mut target = Render::empty(Roi::new(0, 0, 0, 0), 0, false);
    render_posed_into(&mut target, scene, roi, options)?;
    Ok(target)
}

/// [`render_posed`] into an existing result, reusing its buffers as [`render_into`] does (for a
/// batch of crops: no allocation per crop). On error `target` is left unchanged.
pub fn render_posed_into(
    target: &mut Render,
    scene: &PosedScene<'_>,
    roi: Option<Roi>,
    options: RenderOptions,
) -> Result<(), RenderError> {
    let camera = &scene.camera;
    let roi = roi.unwrap_or(Roi::full(camera.width, camera.height));
    roi.check_inside(camera.width, camera.height)?;
    check_pixels(roi.width, roi.height)?;
    check_attribute_values(roi, scene.channels)?;
    rasterize_window(target, scene, roi, options);
    Ok(())
}

/// Errors when an image of `width × height` has more than [`MAX_PIXELS`] pixels (to check
/// before making a buffer of that size).
pub fn check_pixels(width: u32, height: u32) -> Result<(), RenderError> {
    if width as u64 * height as u64 > MAX_PIXELS {
        return Err(RenderError::InvalidInput(format!(
            "a render of {width}×{height} pixels exceeds the limit of {MAX_PIXELS} pixels (8192×8192)"
        )));
    }
    Ok(())
}

/// The most interpolated attribute values one render may hold: 2²⁸ (1 GiB of f32), checked before
/// the buffer is made (a 4,000² window of 1,000 channels asked for 64 GB and aborted the process).
pub const MAX_ATTRIBUTE_VALUES: u64 = 1 << 28;

fn check_attribute_values(roi: Roi, channels: usize) -> Result<(), RenderError> {
    let values = u64::from(roi.width) * u64::from(roi.height) * channels as u64;
    if values > MAX_ATTRIBUTE_VALUES {
        return Err(RenderError::InvalidInput(format!(
            "a render of {}×{} pixels with {channels} attribute channels would hold {values} values, \
             more than the limit of {MAX_ATTRIBUTE_VALUES} (render a smaller window or fewer channels)",
            roi.width, roi.height
        )));
    }
    Ok(())
}

fn check_camera(camera: &Intrinsics) -> Result<(), RenderError> {
    if camera.width == 0 || camera.height == 0 {
        return Err(RenderError::EmptyImage {
            width: camera.width,
            height: camera.height,
        });
    }
    if camera.width > MAX_SIDE || camera.height > MAX_SIDE {
        return Err(RenderError::InvalidInput(format!(
            "the image size {}×{} exceeds the supported {MAX_SIDE} pixels a side",
            camera.width, camera.height
        )));
    }
    camera
        .validate()
        .map_err(|e| RenderError::Camera(e.to_string()))
}
