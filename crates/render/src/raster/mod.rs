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

use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};
use rayon::prelude::*;

use crate::RenderError;

/// The near clipping plane, mm in front of the camera centre. Nothing the microscope images is
/// closer than a micrometre; it only guards the projection against division by ~0.
pub const Z_NEAR: f64 = 1e-3;

/// Triangles at most this many columns wide test each column instead of estimating the span.
const NARROW: f64 = 3.0;

/// 1.5 · 2⁵²: adding and subtracting it rounds an |x| ≤ 2⁵¹ to the nearest integer (the sum lies in
/// [2⁵², 2⁵³), where the spacing of doubles is 1).
const ROUND: f64 = 6_755_399_441_055_744.0;

/// `floor`, exact for |x| ≤ 2⁵¹, inlined (the libm call is not, on the x86-64 baseline) and
/// without branches or integer conversions (a saturating `as i64` is a chain of compares and
/// moves; whether a coordinate lies above or below its rounding is random, so a branch would be
/// mispredicted half the time). Every caller only compares the result with a window of at most
/// 2²⁰ pixels or clamps it to one: beyond 2⁵¹ it is still as far outside, and an infinite
/// coordinate (which gives NaN here) also makes the triangle's area non-finite, which rejects
/// it in `setup_piece` whatever its box.
#[inline(always)]
fn floor(x: f64) -> f64 {
    let r = (x + ROUND) - ROUND;
    r - (r > x) as u32 as f64
}

/// `ceil`, as [`floor`].
#[inline(always)]
fn ceil(x: f64) -> f64 {
    let r = (x + ROUND) - ROUND;
    r + (r < x) as u32 as f64
}

/// Whether to run the AVX2 builds of the hot loops (see `avx2_dispatch`).
#[cfg(target_arch = "x86_64")]
#[inline]
fn has_avx2() -> bool {
    #[cfg(test)]
    if tests::BASELINE_ONLY.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("bmi1")
        && std::arch::is_x86_feature_detected!("bmi2")
        && std::arch::is_x86_feature_detected!("lzcnt")
        && std::arch::is_x86_feature_detected!("popcnt")
}

/// `fn name(args) -> ret` that calls `body(args)` (an `#[inline(always)]` function) compiled
/// for AVX2 when the CPU has it, else as built for the x86-64 baseline. Both builds run the same
/// IEEE operations in the same order — Rust never contracts a multiply and an add into an FMA on
/// its own, and FMA is not enabled — so their results are bit-identical; the AVX2 build is faster
/// because these loops are bound by the number of instructions retired, and VEX three-operand
/// instructions spare most of the register copies of two-operand SSE2 code (the 64×64 incus
/// crop: ~20 % less CPU time).
macro_rules! avx2_dispatch {
    ($(#[$m:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? => $body:ident) => {
        $(#[$m])*
        fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx,avx2,bmi1,bmi2,lzcnt,popcnt")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                if has_avx2() {
                    // SAFETY: the CPU has these features (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}

/// Rows per parallel band. Triangles of the ossicles at 400 mm are ~12 px tall, so a band of 32
/// rows re-visits few triangles, and 1080 rows still give 34 bands to balance over the cores.
const BAND_ROWS: u32 = 32;

/// Windows smaller than this many pixels render on the calling thread, in the fused one-band path:
/// a 64×64 crop costs less than rayon's scheduling, and callers that render many crops
/// parallelise over crops instead.
const PARALLEL_MIN_PIXELS: usize = 160 * 160;

/// Largest supported image side (pixel indices stay exact in i32 and f64).
pub const MAX_SIDE: u32 = 1 << 20;

/// A rectangle of pixels of the full image: columns `x .. x + width`, rows `y .. y + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl Roi {
    pub fn new(x: u32, y: u32, width: u32, height: u32) -> Roi {
        Roi {
            x,
            y,
            width,
            height,
        }
    }

    /// The whole image.
    pub fn full(width: u32, height: u32) -> Roi {
        Roi::new(0, 0, width, height)
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Check that the window is non-empty and lies inside a `image_width × image_height` image.
    pub fn check_inside(&self, image_width: u32, image_height: u32) -> Result<(), RenderError> {
        if self.width == 0 || self.height == 0 {
            return Err(RenderError::EmptyRoi {
                width: self.width,
                height: self.height,
            });
        }
        let right = self.x as u64 + self.width as u64;
        let bottom = self.y as u64 + self.height as u64;
        if right > image_width as u64 || bottom > image_height as u64 {
            return Err(RenderError::RoiOutside {
                x: self.x,
                y: self.y,
                width: self.width,
                height: self.height,
                image_width,
                image_height,
            });
        }
        Ok(())
    }
}

/// Per-vertex attribute values of one mesh: `channels` values per vertex, vertex-major.
#[derive(Debug, Clone, Copy)]
pub enum AttributeValues<'a> {
    F32(&'a [f32]),
    F64(&'a [f64]),
}

/// Per-vertex attributes (any number of channels, f32 or f64) to interpolate over the surface.
/// NaN values are allowed and propagate to the pixels whose triangle uses them.
#[derive(Debug, Clone, Copy)]
pub struct Attributes<'a> {
    pub values: AttributeValues<'a>,
    pub channels: usize,
}

impl<'a> Attributes<'a> {
    pub fn f64(values: &'a [f64], channels: usize) -> Self {
        Attributes {
            values: AttributeValues::F64(values),
            channels,
        }
    }

    pub fn f32(values: &'a [f32], channels: usize) -> Self {
        Attributes {
            values: AttributeValues::F32(values),
            channels,
        }
    }

    fn len(&self) -> usize {
        match self.values {
            AttributeValues::F32(v) => v.len(),
            AttributeValues::F64(v) => v.len(),
        }
    }

    fn to_f64(self) -> Vec<f64> {
        match self.values {
            AttributeValues::F32(v) => v.iter().map(|&x| x as f64).collect(),
            AttributeValues::F64(v) => v.to_vec(),
        }
    }
}

/// One mesh of a scene: geometry in its own (object / CT) frame, its camera-from-object pose and
/// optional per-vertex attributes.
#[derive(Debug, Clone, Copy)]
pub struct SceneMesh<'a> {
    pub vertices: &'a [[f64; 3]],
    pub triangles: &'a [[u32; 3]],
    pub pose: Pose,
    pub attributes: Option<Attributes<'a>>,
}

impl<'a> SceneMesh<'a> {
    pub fn new(mesh: &'a Mesh, pose: Pose) -> Self {
        SceneMesh {
            vertices: &mesh.vertices,
            triangles: &mesh.triangles,
            pose,
            attributes: None,
        }
    }

    pub fn with_attributes(mut self, attributes: Attributes<'a>) -> Self {
        self.attributes = Some(attributes);
        self
    }
}

/// Which per-pixel outputs beyond coverage, ids and depth to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderOptions {
    pub barycentric: bool,
    pub attributes: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            barycentric: true,
            attributes: true,
        }
    }
}

impl RenderOptions {
    /// Coverage, mesh / triangle ids and depth only.
    pub fn visibility() -> Self {
        RenderOptions {
            barycentric: false,
            attributes: false,
        }
    }
}

/// The surface seen at one pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index of the mesh in the scene.
    pub mesh: usize,
    /// Index of the triangle in that mesh.
    pub face: usize,
}

/// The result of [`render`]: per-pixel arrays over the window, row-major (`index = row · width +
/// column`, relative to the window's top-left pixel).
#[derive(Debug, Clone)]
pub struct Render {
    roi: Roi,
    channels: usize,
    /// First global triangle index of each mesh, plus the total.
    offsets: Vec<u32>,
    /// 0 for background, else 1 + the global index of the visible triangle.
    hit: Vec<u32>,
    depth: Vec<f32>,
    barycentric: Vec<[f32; 3]>,
    attributes: Vec<f32>,
    /// Inclusive window rectangle `[x0, y0, x1, y1]` outside which every pixel is background.
    dirty: Option<[i32; 4]>,
}

impl Render {
    fn empty(roi: Roi, channels: usize, barycentric: bool) -> Render {
        let n = roi.len();
        Render {
            roi,
            channels,
            offsets: vec![0],
            hit: vec![0; n],
            depth: vec![0.0; n],
            barycentric: if barycentric {
                vec![[0.0; 3]; n]
            } else {
                Vec::new()
            },
            attributes: vec![f32::NAN; n * channels],
            dirty: None,
        }
    }

    /// The window of the full image these arrays cover.
    pub fn roi(&self) -> Roi {
        self.roi
    }

    pub fn width(&self) -> u32 {
        self.roi.width
    }

    pub fn height(&self) -> u32 {
        self.roi.height
    }

    /// Number of attribute channels (0 when no mesh had attributes or they were not requested).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The surface at window pixel `index`, `None` for background.
    #[inline]
    pub fn hit(&self, index: usize) -> Option<Hit> {
        let h = self.hit[index];
        (h != 0).then(|| self.split(h - 1))
    }

    /// The surface at window column `x`, row `y`.
    pub fn hit_at(&self, x: u32, y: u32) -> Option<Hit> {
        self.hit(y as usize * self.roi.width as usize + x as usize)
    }

    #[inline]
    pub fn is_covered(&self, index: usize) -> bool {
        self.hit[index] != 0
    }

    #[inline]
    fn split(&self, global: u32) -> Hit {
        let mesh = self.offsets.partition_point(|&o| o <= global) - 1;
        Hit {
            mesh,
            face: (global - self.offsets[mesh]) as usize,
        }
    }

    /// Coverage mask.
    pub fn mask(&self) -> Vec<bool> {
        self.hit.iter().map(|&h| h != 0).collect()
    }

    /// Number of covered pixels.
    pub fn covered(&self) -> usize {
        self.hit.iter().filter(|&&h| h != 0).count()
    }

    /// Covered pixels per mesh.
    pub fn pixels_per_mesh(&self) -> Vec<usize> {
        let mut counts = vec![0; self.offsets.len() - 1];
        for &h in &self.hit {
            if h != 0 {
                counts[self.split(h - 1).mesh] += 1;
            }
        }
        counts
    }

    /// Mesh index per pixel, −1 for background.
    pub fn mesh_ids(&self) -> Vec<i32> {
        self.ids(|h| h.mesh as i32)
    }

    /// Triangle index (within its mesh) per pixel, −1 for background.
    pub fn face_ids(&self) -> Vec<i32> {
        self.ids(|h| h.face as i32)
    }

    fn ids(&self, f: impl Fn(Hit) -> i32) -> Vec<i32> {
        // Neighbouring pixels mostly show the same mesh: remember its range of global ids.
        let (mut lo, mut hi, mut mesh) = (0u32, 0u32, 0usize);
        self.hit
            .iter()
            .map(|&h| {
                if h == 0 {
                    return -1;
                }
                let g = h - 1;
                if g < lo || g >= hi {
                    mesh = self.split(g).mesh;
                    (lo, hi) = (self.offsets[mesh], self.offsets[mesh + 1]);
                }
                f(Hit {
                    mesh,
                    face: (g - lo) as usize,
                })
            })
            .collect()
    }

    /// Take the depth, barycentric and attribute buffers out (as [`Render::depth`],
    /// [`Render::barycentric`] and [`Render::attributes`] lay them out) without copying.
    pub fn into_buffers(self) -> (Vec<f32>, Vec<[f32; 3]>, Vec<f32>) {
        (self.depth, self.barycentric, self.attributes)
    }

    /// Camera-frame z of the visible surface (mm), 0 for background.
    pub fn depth(&self) -> &[f32] {
        &self.depth
    }

    /// Perspective-correct barycentric coordinates of the visible point in its triangle (weights of
    /// the triangle's corners in file order), zeros for background; empty unless requested.
    pub fn barycentric(&self) -> &[[f32; 3]] {
        &self.barycentric
    }

    /// Interpolated attributes, [`Render::channels`] per pixel, NaN for background and for meshes
    /// without attributes; empty unless requested.
    pub fn attributes(&self) -> &[f32] {
        &self.attributes
    }
}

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
    let parallel = roi.len() >= PARALLEL_MIN_PIXELS && rayon::current_num_threads() > 1;
    // One window per pose: no per-triangle bounds (a single pass over the triangles culls as
    // cheaply as building them would).
    let posed = PosedScene::build(meshes, camera, options.attributes, parallel, false)?;
    rasterize_window(target, &posed, roi, options);
    Ok(())
}

/// Meshes posed and projected once for a camera, to render many windows (crops) of the same view
/// with [`render_posed`] / [`render_posed_into`]: the vertex transform, the input checks and the
/// per-triangle screen bounds are paid once per pose instead of once per window, and each window
/// sets up only the triangles whose bounds reach it. The result of each window is bit-identical
/// to [`render`] with the same meshes, camera and window (both cull the back faces of closed
/// meshes once this thread has seen the mesh before; a render that did not cull can differ only
/// at depth ties of the near and far side of a closed surface, see `crate::facing`).
#[derive(Debug, Clone)]
pub struct PosedScene<'a> {
    camera: Intrinsics,
    meshes: Vec<Posed<'a>>,
    /// First global triangle index of each mesh, plus the total.
    offsets: Vec<u32>,
    /// Attribute channels (0 when no mesh has attributes or they were not kept).
    channels: usize,
}

impl<'a> PosedScene<'a> {
    /// Pose and project `meshes` for `camera` (whose `width × height` is the full image). Errors as
    /// [`render`] does on the camera and the meshes.
    pub fn new(meshes: &[SceneMesh<'a>], camera: &Intrinsics) -> Result<Self, RenderError> {
        check_camera(camera)?;
        let parallel = rayon::current_num_threads() > 1
            && meshes.iter().map(|m| m.vertices.len()).sum::<usize>() >= PARALLEL_MIN_VERTICES;
        PosedScene::build(meshes, camera, true, parallel, true)
    }

    /// The camera the scene was projected with.
    pub fn camera(&self) -> &Intrinsics {
        &self.camera
    }

    fn build(
        meshes: &[SceneMesh<'a>],
        camera: &Intrinsics,
        attributes: bool,
        parallel: bool,
        bounds: bool,
    ) -> Result<Self, RenderError> {
        let channels = check_meshes(meshes)?;
        let total: u64 = meshes.iter().map(|m| m.triangles.len() as u64).sum();
        if total >= u32::MAX as u64 {
            return Err(RenderError::InvalidInput(format!(
                "the scene has {total} triangles; at most {} are supported",
                u32::MAX - 1
            )));
        }
        let mut offsets = Vec::with_capacity(meshes.len() + 1);
        let mut acc = 0u32;
        for m in meshes {
            offsets.push(acc);
            acc += m.triangles.len() as u32;
        }
        offsets.push(acc);
        let channels = if attributes { channels } else { 0 };
        Ok(PosedScene {
            camera: *camera,
            meshes: meshes
                .iter()
                .map(|m| Posed::new(m, camera, channels, parallel, bounds))
                .collect(),
            offsets,
            channels,
        })
    }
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
    rasterize_window(target, scene, roi, options);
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

/// Scenes with at least this many vertices are posed in parallel by [`PosedScene::new`].
const PARALLEL_MIN_VERTICES: usize = 32 * 1024;

/// Rasterize and resolve the (valid) window `roi` of `scene` into `target`.
fn rasterize_window(target: &mut Render, scene: &PosedScene<'_>, roi: Roi, options: RenderOptions) {
    let camera = &scene.camera;
    let channels = if options.attributes {
        scene.channels
    } else {
        0
    };
    // Small windows take the fused one-band path on this thread; larger ones are banded, the
    // bands run in parallel when the pool has threads (else one band, on this thread).
    let small = roi.len() < PARALLEL_MIN_PIXELS;
    let parallel = !small && rayon::current_num_threads() > 1;
    let w = roi.width as usize;
    let n = roi.len();
    let reuse = target.hit.len() == n
        && target.roi.width == roi.width
        && target.channels == channels
        && target.barycentric.len() == if options.barycentric { n } else { 0 };
    if !reuse {
        *target = Render::empty(roi, channels, options.barycentric);
    }
    target.roi = roi;
    target.offsets.clear();
    target.offsets.extend_from_slice(&scene.offsets);
    // Pixels outside last time's dirty rectangle are still background; only it needs clearing.
    let stale = target.dirty.take();
    let (ox, oy) = (camera.cx - roi.x as f64, camera.cy - roi.y as f64);

    // The per-triangle setups live in a per-thread scratch vector: callers rendering many crops
    // would otherwise pay an allocation, its page faults and its regrowth copies every time.
    let mut setups: Vec<Setup> = SCRATCH.with(|s| std::mem::take(&mut *s.borrow_mut()));
    setups.clear();

    if small {
        // One band: set up each triangle and rasterize it at once, in scene order (the order the
        // banded path keeps too), keeping only the setups that won a pixel for the resolve pass.
        let mut band = Band {
            y0: 0,
            triangles: &[],
            hit: &mut target.hit,
            depth: &mut target.depth,
            barycentric: &mut target.barycentric,
            attributes: &mut target.attributes,
        };
        band.clear(stale, w, channels);
        let mut cand = CANDIDATES.with(|c| std::mem::take(&mut *c.borrow_mut()));
        let dirty = rasterize_fused(scene, roi, &mut band, &mut setups, &mut cand);
        let ctx = Resolve {
            camera,
            roi,
            dirty,
            offsets: &scene.offsets,
            meshes: &scene.meshes,
            channels,
        };
        resolve_band(&mut band, &setups, &ctx, w);
        target.dirty = dirty;
        SCRATCH.with(|s| *s.borrow_mut() = setups);
        CANDIDATES.with(|c| *c.borrow_mut() = cand);
        return;
    }

    for (mi, p) in scene.meshes.iter().enumerate() {
        let base = scene.offsets[mi];
        let view = View {
            p,
            ox,
            oy,
            roi,
            base,
        };
        if parallel {
            let chunks: Vec<Vec<Setup>> = p
                .triangles
                .par_chunks(1024)
                .enumerate()
                .map(|(ci, chunk)| {
                    let mut out = Vec::new();
                    setup_chunk(&view, chunk, base + (ci * 1024) as u32, mi as u32, &mut out);
                    out
                })
                .collect();
            setups.extend(chunks.into_iter().flatten());
        } else {
            setup_chunk(&view, p.triangles, base, mi as u32, &mut setups);
        }
    }
    target.dirty = setups.iter().fold(None, |acc: Option<[i32; 4]>, s| {
        Some(match acc {
            None => [s.x0, s.y0, s.x1, s.y1],
            Some(d) => [
                d[0].min(s.x0),
                d[1].min(s.y0),
                d[2].max(s.x1),
                d[3].max(s.y1),
            ],
        })
    });
    let Render {
        hit,
        depth,
        barycentric,
        attributes,
        dirty,
        ..
    } = target;

    // Bin the triangles by band (counting sort keeps each band's list in scene order, so the
    // result does not depend on the thread count).
    let band_rows = if parallel { BAND_ROWS } else { roi.height };
    let num_bands = roi.height.div_ceil(band_rows) as usize;
    let mut counts = vec![0usize; num_bands + 1];
    for s in &setups {
        for b in (s.y0 as u32 / band_rows)..=(s.y1 as u32 / band_rows) {
            counts[b as usize + 1] += 1;
        }
    }
    for b in 0..num_bands {
        counts[b + 1] += counts[b];
    }
    let mut binned = vec![0u32; counts[num_bands]];
    let mut fill = counts.clone();
    for (i, s) in setups.iter().enumerate() {
        for b in (s.y0 as u32 / band_rows)..=(s.y1 as u32 / band_rows) {
            binned[fill[b as usize]] = i as u32;
            fill[b as usize] += 1;
        }
    }

    let ctx = Resolve {
        camera,
        roi,
        dirty: *dirty,
        offsets: &scene.offsets,
        meshes: &scene.meshes,
        channels,
    };
    let rows = band_rows as usize * w;
    let mut bands: Vec<Band<'_>> = Vec::with_capacity(num_bands);
    {
        let mut bary_chunks = barycentric.chunks_mut(rows);
        let mut attr_chunks = attributes.chunks_mut(rows * channels.max(1));
        for (b, (hit, depth)) in hit.chunks_mut(rows).zip(depth.chunks_mut(rows)).enumerate() {
            bands.push(Band {
                y0: b as u32 * band_rows,
                triangles: &binned[counts[b]..counts[b + 1]],
                hit,
                depth,
                barycentric: bary_chunks.next().unwrap_or(&mut []),
                attributes: if channels > 0 {
                    attr_chunks.next().unwrap_or(&mut [])
                } else {
                    &mut []
                },
            });
        }
    }
    let work = |band: Band<'_>| {
        let mut band = band;
        band_work(&mut band, stale, &setups, &ctx, w);
    };
    if parallel {
        bands.into_par_iter().for_each(work);
    } else {
        bands.into_iter().for_each(work);
    }

    SCRATCH.with(|s| *s.borrow_mut() = setups);
}

/// Validate every mesh; returns the common attribute channel count (0 when none has attributes).
fn check_meshes(meshes: &[SceneMesh<'_>]) -> Result<usize, RenderError> {
    let mut channels: Option<(usize, usize)> = None;
    for (mi, m) in meshes.iter().enumerate() {
        let p = &m.pose;
        if !p
            .rotation
            .matrix()
            .iter()
            .chain(p.translation.iter())
            .all(|x| x.is_finite())
        {
            return Err(RenderError::NonFinitePose { mesh: mi });
        }
        if let Some(vertex) = m
            .vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(RenderError::NonFiniteVertex { mesh: mi, vertex });
        }
        let nv = m.vertices.len();
        for (t, tri) in m.triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as usize >= nv) {
                return Err(RenderError::IndexOutOfRange {
                    mesh: mi,
                    triangle: t,
                    vertex: v,
                    num_vertices: nv,
                });
            }
        }
        if let Some(a) = &m.attributes {
            if a.channels == 0 || a.len() != nv * a.channels {
                return Err(RenderError::AttributeLength {
                    mesh: mi,
                    got: a.len(),
                    num_vertices: nv,
                    channels: a.channels,
                });
            }
            match channels {
                None => channels = Some((mi, a.channels)),
                Some((first, expected)) if expected != a.channels => {
                    return Err(RenderError::AttributeChannels {
                        mesh: mi,
                        got: a.channels,
                        first,
                        expected,
                    });
                }
                Some(_) => {}
            }
        }
    }
    Ok(channels.map_or(0, |(_, c)| c))
}

/// A mesh's vertices in the camera frame and projected (before the window offset).
#[derive(Debug, Clone)]
struct Posed<'a> {
    triangles: &'a [[u32; 3]],
    /// Camera-frame positions (mm).
    cam: Vec<[f64; 3]>,
    /// `fx·x/z`, `fy·y/z` and `1/z`: a window's continuous pixel coordinates are the first two plus
    /// `(cx − roi.x, cy − roi.y)`, added per window in the same order of operations as
    /// `fx·x/z + (cx − roi.x)`, so every window sees bit-identical corners. Zeros (`1/z = 0`)
    /// when `cam[i][2] < Z_NEAR`.
    proj: Vec<[f64; 3]>,
    /// Attribute values, vertex-major, when the mesh has them and they were requested.
    attributes: Option<Vec<f64>>,
    /// Per triangle `[min u, min v, max u, max v]` of `proj` (unbounded for triangles crossing
    /// the near plane, empty for triangles entirely behind it), for culling windows; empty when
    /// not built.
    bounds: Vec<[f64; 4]>,
    /// The focal lengths, for near-plane clip points (`u = fx·x/z + (cx − roi.x)`).
    fx: f64,
    fy: f64,
    /// Per triangle, the sign of its projected area that marks it as facing away from the
    /// camera, or 0 (see [`crate::facing`]); `None` when nothing of this mesh may be culled in
    /// this pose.
    cull: Option<(crate::facing::Windings, f64)>,
}

impl<'a> Posed<'a> {
    fn new(
        m: &SceneMesh<'a>,
        k: &Intrinsics,
        channels: usize,
        parallel: bool,
        bounds: bool,
    ) -> Self {
        let (cam, proj) = if parallel {
            m.vertices
                .par_iter()
                .map(|v| project_vertex(v, &m.pose, k))
                .unzip()
        } else {
            project_vertices(m.vertices, &m.pose, k)
        };
        // Outward windings are back-facing where the projected area has the sign of
        // fx·fy·det R (see `crate::facing`); a vertex behind the near plane disables culling.
        let det = m.pose.rotation.matrix().determinant();
        let sign = (k.fx * k.fy).signum() * det.signum();
        let cull = (proj.iter().all(|s| s[2] > 0.0) && det != 0.0)
            .then(|| crate::facing::windings(m.vertices, m.triangles))
            .flatten()
            .map(|w| (w, sign));
        const EMPTY: [f64; 4] = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        // Any window's offset is at most this large (|cx − roi.x| ≤ |cx| + width).
        let offset = k.cx.abs() + k.cy.abs() + k.width as f64 + k.height as f64;
        let bounds = if bounds {
            m.triangles
                .iter()
                .enumerate()
                .map(|(t, tri)| {
                    let s = tri.map(|v| proj[v as usize]);
                    match s.iter().filter(|s| s[2] > 0.0).count() {
                        3 => {
                            let b = [
                                lo(lo(s[0][0], s[1][0]), s[2][0]),
                                lo(lo(s[0][1], s[1][1]), s[2][1]),
                                hi(hi(s[0][0], s[1][0]), s[2][0]),
                                hi(hi(s[0][1], s[1][1]), s[2][1]),
                            ];
                            // Back-facing triangles get an empty box. `setup_piece` decides on
                            // the area in window coordinates (`proj` + the window offset),
                            // whose rounding differs: both are within 20·2⁻⁵³·M·S of the exact
                            // area (M bounds the window coordinates, S the extent), so a
                            // margin of 2⁻⁴⁶·M·S (> 40·2⁻⁵³·M·S) leaves only the triangles
                            // that `setup_piece` culls too; the few near edge-on ones it
                            // decides itself.
                            let c = cull.as_ref().map_or(0.0, |(w, sign)| w[t] as f64 * sign);
                            let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1])
                                - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
                            let big = b.iter().fold(0.0f64, |a, x| a.max(x.abs())) + offset;
                            let extent = (b[2] - b[0]) + (b[3] - b[1]);
                            // 2⁻⁴⁶ = 64 · 2⁻⁵².
                            let margin = big * extent * (64.0 * f64::EPSILON);
                            if area * c > margin { EMPTY } else { b }
                        }
                        0 => EMPTY,
                        _ => [
                            f64::NEG_INFINITY,
                            f64::NEG_INFINITY,
                            f64::INFINITY,
                            f64::INFINITY,
                        ],
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        Posed {
            triangles: m.triangles,
            cull,
            cam,
            proj,
            attributes: if channels > 0 {
                m.attributes.map(|a| a.to_f64())
            } else {
                None
            },
            bounds,
            fx: k.fx,
            fy: k.fy,
        }
    }
}

/// Camera-frame position and projection (before the window offset, see [`Posed::proj`]) of
/// object-frame vertex `v`.
#[inline(always)]
fn project_vertex(v: &[f64; 3], pose: &Pose, k: &Intrinsics) -> ([f64; 3], [f64; 3]) {
    let r = pose.rotation.matrix();
    let t = pose.translation;
    let c = [
        r[(0, 0)] * v[0] + r[(0, 1)] * v[1] + r[(0, 2)] * v[2] + t[0],
        r[(1, 0)] * v[0] + r[(1, 1)] * v[1] + r[(1, 2)] * v[2] + t[1],
        r[(2, 0)] * v[0] + r[(2, 1)] * v[1] + r[(2, 2)] * v[2] + t[2],
    ];
    let s = if c[2] >= Z_NEAR {
        let q = 1.0 / c[2];
        [k.fx * c[0] * q, k.fy * c[1] * q, q]
    } else {
        [0.0; 3]
    };
    (c, s)
}

type Projected = (Vec<[f64; 3]>, Vec<[f64; 3]>);

avx2_dispatch!(
    /// [`project_vertex`] of every vertex, on this thread.
    fn project_vertices(vertices: &[[f64; 3]], pose: &Pose, k: &Intrinsics) -> Projected =>
        project_vertices_body
);

#[inline(always)]
fn project_vertices_body(vertices: &[[f64; 3]], pose: &Pose, k: &Intrinsics) -> Projected {
    vertices.iter().map(|v| project_vertex(v, pose, k)).unzip()
}

/// A posed mesh seen through one window: window coordinates are `proj + (ox, oy)`.
struct View<'a, 'b> {
    p: &'b Posed<'a>,
    ox: f64,
    oy: f64,
    roi: Roi,
    /// Global index of the mesh's first triangle.
    base: u32,
}

impl View<'_, '_> {
    /// The projected-area sign at which global triangle `id` is culled, 0 for never.
    #[inline(always)]
    fn cull(&self, id: u32) -> f64 {
        self.cull_local((id - self.base) as usize)
    }

    /// [`View::cull`] of the mesh's triangle `t`.
    #[inline(always)]
    fn cull_local(&self, t: usize) -> f64 {
        match &self.p.cull {
            Some((w, sign)) => w[t] as f64 * sign,
            None => 0.0,
        }
    }

    /// Window-relative continuous pixel coordinates and `1/z` of vertex `v`.
    #[inline(always)]
    fn screen(&self, v: u32) -> [f64; 3] {
        let s = self.p.proj[v as usize];
        [s[0] + self.ox, s[1] + self.oy, s[2]]
    }

    #[inline(always)]
    fn corner(&self, v: u32) -> Corner {
        let s = self.screen(v);
        Corner {
            x: s[0],
            y: s[1],
            q: s[2],
            key: v as u64,
        }
    }
}

/// One edge's function `a·x + (b·y + c)`, oriented positive inside, and whether a pixel centre
/// exactly on it belongs to this triangle (top-left rule).
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: f64,
    /// `1/a` (∞ for a horizontal edge), for the span estimate.
    inv_a: f64,
    b: f64,
    c: f64,
    owns_ties: bool,
}

impl Edge {
    #[inline(always)]
    fn row(&self, y: f64) -> f64 {
        self.b * y + self.c
    }

    #[inline(always)]
    fn inside(&self, x: f64, row: f64) -> bool {
        let e = self.a * x + row;
        e > 0.0 || (e == 0.0 && self.owns_ties)
    }

    /// [`Edge::inside`] without short-circuit branches.
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    fn inside_nb(&self, x: f64, row: f64) -> bool {
        let e = self.a * x + row;
        (e > 0.0) | ((e == 0.0) & self.owns_ties)
    }
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Vec<Setup>> = const { std::cell::RefCell::new(Vec::new()) };
    static CANDIDATES: std::cell::RefCell<Vec<u32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A projected triangle (or a near-clipped piece of one) ready to rasterize.
#[derive(Debug, Clone, Copy)]
struct Setup {
    /// Global triangle index.
    id: u32,
    mesh: u32,
    /// A piece of a triangle cut by the near plane: its corners are not the triangle's.
    clipped: bool,
    x0: i32,
    x1: i32,
    y0: i32,
    y1: i32,
    edges: [Edge; 3],
    /// `1/z = q0 + qx·x + qy·y` over the window.
    q0: f64,
    qx: f64,
    qy: f64,
    /// `1/z` at the corners and twice the projected area, for perspective-correct barycentrics.
    q: [f64; 3],
    area: f64,
}

/// A projected corner: screen position, `1/z`, and a key that orders the corners shared between
/// triangles identically for both (the vertex index, or a unique key for clip points).
#[derive(Debug, Clone, Copy)]
struct Corner {
    x: f64,
    y: f64,
    q: f64,
    key: u64,
}

/// Whether no pixel centre of the `w × h` window can lie in the window-coordinate bounding box
/// `[min_x, max_x] × [min_y, max_y]` (pixel i is a candidate when min ≤ i + 0.5 ≤ max).
/// Evaluated without branches: the outcome is random from one triangle to the next.
#[inline(always)]
fn no_pixel_centre(min_x: f64, max_x: f64, min_y: f64, max_y: f64, w: f64, h: f64) -> bool {
    !((max_x > 0.5) & (max_y > 0.5) & (min_x < w - 0.5) & (min_y < h - 0.5))
        | (floor((max_x - 0.5).min(w)) < min_x - 0.5)
        | (floor((max_y - 0.5).min(h)) < min_y - 0.5)
}

#[inline(always)]
fn lo(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

#[inline(always)]
fn hi(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// The triangles of `view`'s mesh that may cover a pixel centre of its window, in scene order,
/// into `out`: those in front of the near plane whose bounding box holds a pixel centre (the
/// cheap rejection of the many that do not, most of them in a crop), and those crossing it.
/// A first pass of its own, written without branches, so that the exact setup only sees
/// triangles that mostly do cover something.
///
/// `AVX`: built for AVX2, and called only where the CPU has it (four triangles at a time, the
/// same tests with the same IEEE operations, so the same triangles).
#[inline(always)]
fn candidates<const AVX: bool>(view: &View<'_, '_>, out: &mut Vec<u32>) {
    let p = view.p;
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    out.clear();
    // Each triangle's index is written at the next free slot (at most its own) and kept by
    // advancing the slot when it passes.
    out.resize(p.triangles.len(), 0);
    #[cfg(target_arch = "x86_64")]
    let (start, mut k) = if AVX {
        // SAFETY: `AVX` is only set in the AVX2 build, run where the CPU has AVX2.
        unsafe { candidates_avx2(view, out) }
    } else {
        (0, 0)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let (start, mut k) = (0, 0);
    if p.bounds.is_empty() {
        for (i, tri) in p.triangles.iter().enumerate().skip(start) {
            out[k] = i as u32;
            k += is_candidate(view, tri, view.cull_local(i)) as usize;
        }
    } else {
        // The bounds are the same min / max of the corners before the window offset; adding it
        // is monotone, so `bound + offset` is exactly the min / max of the offset corners.
        let (ox, oy) = (view.ox, view.oy);
        for (i, b) in p.bounds.iter().enumerate().skip(start) {
            let reject = no_pixel_centre(b[0] + ox, b[2] + ox, b[1] + oy, b[3] + oy, w, h);
            out[k] = i as u32;
            k += !reject as usize;
        }
    }
    out.truncate(k);
}

/// [`candidates`] of the first multiple of four triangles, four per 256-bit register: writes
/// them to `out` (as long as the triangles) and returns how many triangles it
/// did and how many candidates it found. Every test is the scalar one, lane by lane, with the
/// same IEEE operations in the same order: `min_pd(a, b)` / `max_pd(a, b)` select as [`lo`] /
/// [`hi`] do (the second operand when unordered), `min_pd(x, w)` as `x.min(w)` for a non-NaN
/// `w`, the compares are the ordered (false on NaN) ones, and `floor_pd` equals [`floor`] on
/// every value that decides anything (below 2⁵¹; larger ones are clamped to the window first).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2")]
fn candidates_avx2(view: &View<'_, '_>, out: &mut [u32]) -> (usize, usize) {
    use std::arch::x86_64::*;
    let p = view.p;
    let n = p.triangles.len() / 4 * 4;
    assert!(out.len() >= n);
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    let half = _mm256_set1_pd(0.5);
    let (vw, vh) = (_mm256_set1_pd(w), _mm256_set1_pd(h));
    let (wl, hl) = (_mm256_set1_pd(w - 0.5), _mm256_set1_pd(h - 0.5));
    let (ox, oy) = (_mm256_set1_pd(view.ox), _mm256_set1_pd(view.oy));
    let zero = _mm256_setzero_pd();
    // Whether no pixel centre lies in the boxes: `no_pixel_centre`, lane by lane.
    let outside = |min_x: __m256d, max_x: __m256d, min_y: __m256d, max_y: __m256d| {
        let inside = _mm256_and_pd(
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(max_x, half),
                _mm256_cmp_pd::<_CMP_GT_OQ>(max_y, half),
            ),
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_LT_OQ>(min_x, wl),
                _mm256_cmp_pd::<_CMP_LT_OQ>(min_y, hl),
            ),
        );
        let gap_x = _mm256_cmp_pd::<_CMP_LT_OQ>(
            _mm256_floor_pd(_mm256_min_pd(_mm256_sub_pd(max_x, half), vw)),
            _mm256_sub_pd(min_x, half),
        );
        let gap_y = _mm256_cmp_pd::<_CMP_LT_OQ>(
            _mm256_floor_pd(_mm256_min_pd(_mm256_sub_pd(max_y, half), vh)),
            _mm256_sub_pd(min_y, half),
        );
        _mm256_or_pd(
            _mm256_andnot_pd(inside, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))),
            _mm256_or_pd(gap_x, gap_y),
        )
    };
    let mut k = 0;
    let mut emit = |t: usize, keep: __m256d| {
        let m = _mm256_movemask_pd(keep) as usize;
        for lane in 0..4 {
            out[k] = (t + lane) as u32;
            k += (m >> lane) & 1;
        }
    };
    if p.bounds.is_empty() {
        let proj = p.proj.as_ptr() as *const f64;
        let tris = p.triangles.as_ptr() as *const i32;
        let (cull, sign) = match &p.cull {
            Some((w, sign)) => (Some(w), *sign),
            None => (None, 0.0),
        };
        let sign = _mm256_set1_pd(sign);
        for t in (0..n).step_by(4) {
            // SAFETY: triangles t .. t + 4 exist (t + 4 ≤ n) and their vertex indices were
            // checked against the vertex count, so every gathered `proj` element exists.
            let corner = |c: i32| unsafe {
                let v = _mm_i32gather_epi32::<4>(
                    tris.add(3 * t),
                    _mm_setr_epi32(c, 3 + c, 6 + c, 9 + c),
                );
                let v = _mm256_cvtepu32_epi64(v);
                let i = _mm256_add_epi64(_mm256_add_epi64(v, v), v);
                [
                    _mm256_add_pd(_mm256_i64gather_pd::<8>(proj, i), ox),
                    _mm256_add_pd(_mm256_i64gather_pd::<8>(proj.add(1), i), oy),
                    _mm256_i64gather_pd::<8>(proj.add(2), i),
                ]
            };
            let sc = [corner(0), corner(1), corner(2)];
            let pos = |c: usize| _mm256_cmp_pd::<_CMP_GT_OQ>(sc[c][2], zero);
            let front = _mm256_and_pd(_mm256_and_pd(pos(0), pos(1)), pos(2));
            let any = _mm256_or_pd(_mm256_or_pd(pos(0), pos(1)), pos(2));
            let reject = outside(
                _mm256_min_pd(_mm256_min_pd(sc[0][0], sc[1][0]), sc[2][0]),
                _mm256_max_pd(_mm256_max_pd(sc[0][0], sc[1][0]), sc[2][0]),
                _mm256_min_pd(_mm256_min_pd(sc[0][1], sc[1][1]), sc[2][1]),
                _mm256_max_pd(_mm256_max_pd(sc[0][1], sc[1][1]), sc[2][1]),
            );
            let area = _mm256_sub_pd(
                _mm256_mul_pd(
                    _mm256_sub_pd(sc[1][0], sc[0][0]),
                    _mm256_sub_pd(sc[2][1], sc[0][1]),
                ),
                _mm256_mul_pd(
                    _mm256_sub_pd(sc[1][1], sc[0][1]),
                    _mm256_sub_pd(sc[2][0], sc[0][0]),
                ),
            );
            let c = match cull {
                Some(w) => {
                    let b = i32::from_le_bytes([
                        w[t] as u8,
                        w[t + 1] as u8,
                        w[t + 2] as u8,
                        w[t + 3] as u8,
                    ]);
                    _mm256_mul_pd(
                        _mm256_cvtepi32_pd(_mm_cvtepi8_epi32(_mm_cvtsi32_si128(b))),
                        sign,
                    )
                }
                None => zero,
            };
            let back = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_mul_pd(area, c), zero);
            let keep = _mm256_or_pd(
                _mm256_andnot_pd(_mm256_or_pd(reject, back), front),
                _mm256_andnot_pd(front, any),
            );
            emit(t, keep);
        }
    } else {
        let b = p.bounds.as_ptr() as *const f64;
        for t in (0..n).step_by(4) {
            // SAFETY: the bounds of triangles t .. t + 4 exist (t + 4 ≤ n).
            let r = unsafe {
                [
                    _mm256_loadu_pd(b.add(4 * t)),
                    _mm256_loadu_pd(b.add(4 * t + 4)),
                    _mm256_loadu_pd(b.add(4 * t + 8)),
                    _mm256_loadu_pd(b.add(4 * t + 12)),
                ]
            };
            // Transpose the four [min u, min v, max u, max v] rows.
            let (t0, t1) = (
                _mm256_unpacklo_pd(r[0], r[1]),
                _mm256_unpackhi_pd(r[0], r[1]),
            );
            let (t2, t3) = (
                _mm256_unpacklo_pd(r[2], r[3]),
                _mm256_unpackhi_pd(r[2], r[3]),
            );
            let reject = outside(
                _mm256_add_pd(_mm256_permute2f128_pd::<0x20>(t0, t2), ox),
                _mm256_add_pd(_mm256_permute2f128_pd::<0x31>(t0, t2), ox),
                _mm256_add_pd(_mm256_permute2f128_pd::<0x20>(t1, t3), oy),
                _mm256_add_pd(_mm256_permute2f128_pd::<0x31>(t1, t3), oy),
            );
            emit(
                t,
                _mm256_andnot_pd(reject, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))),
            );
        }
    }
    (n, k)
}

/// Whether triangle `tri` is a candidate of [`candidates`], from the vertices.
#[inline(always)]
fn is_candidate(view: &View<'_, '_>, tri: &[u32; 3], cull: f64) -> bool {
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    let sc = [
        view.screen(tri[0]),
        view.screen(tri[1]),
        view.screen(tri[2]),
    ];
    // q = 1/z > 0 marks a vertex in front of the near plane (see `Posed::new`).
    let front = (sc[0][2] > 0.0) & (sc[1][2] > 0.0) & (sc[2][2] > 0.0);
    let any = (sc[0][2] > 0.0) | (sc[1][2] > 0.0) | (sc[2][2] > 0.0);
    let reject = no_pixel_centre(
        lo(lo(sc[0][0], sc[1][0]), sc[2][0]),
        hi(hi(sc[0][0], sc[1][0]), sc[2][0]),
        lo(lo(sc[0][1], sc[1][1]), sc[2][1]),
        hi(hi(sc[0][1], sc[1][1]), sc[2][1]),
        w,
        h,
    );
    // The back-face test of `setup_piece`, on the same window coordinates in the same order of
    // operations, so that both decide alike.
    let area = (sc[1][0] - sc[0][0]) * (sc[2][1] - sc[0][1])
        - (sc[1][1] - sc[0][1]) * (sc[2][0] - sc[0][0]);
    let back = area * cull > 0.0;
    (front & !reject & !back) | (!front & any)
}

/// Set up candidate triangle `tri` for the window: `emit` receives its setup (or, for a triangle
/// crossing the near plane, those of its clipped pieces), unless it covers no pixel centre.
#[inline(always)]
fn setup_triangle(
    view: &View<'_, '_>,
    tri: &[u32; 3],
    (id, mesh): (u32, u32),
    emit: &mut impl FnMut(Setup),
) {
    let in_front = [tri[0], tri[1], tri[2]].map(|v| view.p.proj[v as usize][2] > 0.0);
    if in_front.iter().all(|&f| f) {
        let c = [
            view.corner(tri[0]),
            view.corner(tri[1]),
            view.corner(tri[2]),
        ];
        if let Some(s) = setup_piece(c, (id, mesh, false), view.roi, view.cull(id)) {
            emit(s);
        }
    } else if in_front.iter().any(|&f| f) {
        setup_clipped(view, tri, in_front, (id, mesh), emit);
    }
}

/// The rare triangle crossing the near plane, kept out of the hot loop.
#[cold]
#[inline(never)]
fn setup_clipped(
    view: &View<'_, '_>,
    tri: &[u32; 3],
    in_front: [bool; 3],
    (id, mesh): (u32, u32),
    emit: &mut impl FnMut(Setup),
) {
    let p = view.p;
    // Sutherland–Hodgman against z = Z_NEAR in camera space; the clip point of an edge is computed
    // from its lower-numbered vertex so that neighbours sharing the edge get the same point.
    let mut poly: Vec<Corner> = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (fa, fb) = (in_front[i], in_front[(i + 1) % 3]);
        if fa {
            poly.push(view.corner(a));
        }
        if fa != fb {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            let (pl, ph) = (p.cam[lo as usize], p.cam[hi as usize]);
            let s = (Z_NEAR - pl[2]) / (ph[2] - pl[2]);
            let c = [
                pl[0] + s * (ph[0] - pl[0]),
                pl[1] + s * (ph[1] - pl[1]),
                Z_NEAR,
            ];
            let q = 1.0 / Z_NEAR;
            poly.push(Corner {
                x: p.fx * c[0] * q + view.ox,
                y: p.fy * c[1] * q + view.oy,
                q,
                key: (1u64 << 63) | (((lo as u64) << 31) ^ hi as u64),
            });
        }
    }
    for k in 1..poly.len().saturating_sub(1) {
        if let Some(s) = setup_piece(
            [poly[0], poly[k], poly[k + 1]],
            (id, mesh, true),
            view.roi,
            0.0,
        ) {
            emit(s);
        }
    }
}

/// Set up one projected triangle: pixel-centre bounding box in the window, edge functions
/// oriented by the projected signed area, and the `1/z` plane. Triangles covering no pixel centre
/// of the window, and triangles seen exactly edge-on, are dropped.
#[inline(always)]
fn setup_piece(
    c: [Corner; 3],
    (id, mesh, clipped): (u32, u32, bool),
    roi: Roi,
    cull: f64,
) -> Option<Setup> {
    let (w, h) = (roi.width as f64, roi.height as f64);
    let min_x = c[0].x.min(c[1].x).min(c[2].x);
    let max_x = c[0].x.max(c[1].x).max(c[2].x);
    let min_y = c[0].y.min(c[1].y).min(c[2].y);
    let max_y = c[0].y.max(c[1].y).max(c[2].y);
    // Pixel i is a candidate when its centre i + 0.5 lies in [min, max].
    let x0 = ceil((min_x - 0.5).max(-1.0));
    let x1 = floor((max_x - 0.5).min(w));
    let y0 = ceil((min_y - 0.5).max(-1.0));
    let y1 = floor((max_y - 0.5).min(h));
    let (x0, x1, y0, y1) = (x0.max(0.0), x1.min(w - 1.0), y0.max(0.0), y1.min(h - 1.0));
    // Written so that NaN also rejects.
    if !(x0 <= x1 && y0 <= y1) {
        return None;
    }
    let area = (c[1].x - c[0].x) * (c[2].y - c[0].y) - (c[1].y - c[0].y) * (c[2].x - c[0].x);
    // Facing away from the camera on a closed surface: never the nearest (`crate::facing`).
    if area == 0.0 || !area.is_finite() || area * cull > 0.0 {
        return None;
    }
    let sign = area.signum();
    let mut edges = [Edge {
        a: 0.0,
        inv_a: 0.0,
        b: 0.0,
        c: 0.0,
        owns_ties: false,
    }; 3];
    for (i, edge) in edges.iter_mut().enumerate() {
        // Edge i is opposite corner i, running from corner i+1 to corner i+2; its function is
        // positive towards corner i once multiplied by the area's sign.
        let (p, q) = (c[(i + 1) % 3], c[(i + 2) % 3]);
        // Which vertex number is lower is random: select the coordinates, do not branch.
        let swap = q.key < p.key;
        let pick = |x: f64, y: f64| std::hint::select_unpredictable(swap, x, y);
        let (lo_x, lo_y, hi_x, hi_y) = (
            pick(q.x, p.x),
            pick(q.y, p.y),
            pick(p.x, q.x),
            pick(p.y, q.y),
        );
        let s = pick(-sign, sign);
        let a = -(hi_y - lo_y);
        let b = hi_x - lo_x;
        let cc = -(a * lo_x) - b * lo_y;
        let (a, b, cc) = (s * a, s * b, s * cc);
        *edge = Edge {
            a,
            // Only wide triangles use the span estimate; narrow ones test every column.
            inv_a: if x1 - x0 > NARROW { 1.0 / a } else { 0.0 },
            b,
            c: cc,
            owns_ties: (a > 0.0) | ((a == 0.0) & (b > 0.0)),
        };
    }
    let inv = 1.0 / area.abs();
    let qx = (edges[1].a * (c[1].q - c[0].q) + edges[2].a * (c[2].q - c[0].q)) * inv;
    let qy = (edges[1].b * (c[1].q - c[0].q) + edges[2].b * (c[2].q - c[0].q)) * inv;
    Some(Setup {
        id,
        mesh,
        clipped,
        x0: x0 as i32,
        x1: x1 as i32,
        y0: y0 as i32,
        y1: y1 as i32,
        edges,
        q0: c[0].q - qx * c[0].x - qy * c[0].y,
        qx,
        qy,
        q: [c[0].q, c[1].q, c[2].q],
        area: area.abs(),
    })
}

/// [`setup_piece`] of four candidate triangles (mesh triangles `ks` of `view`), one per lane of
/// 256-bit registers, with the same IEEE operations in the same order lane by lane (no FMA;
/// `min_pd` / `max_pd` of the corner coordinates as `f64::min` / `max` on the finite values
/// they are, `ceil_pd` / `floor_pd` as [`ceil`] / [`floor`] wherever the result decides
/// anything, `blendv` for the selections, copysign for `signum` of a non-zero area), so the
/// setups are bit-identical to the scalar ones.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2")]
fn setup4_avx2(view: &View<'_, '_>, ks: [u32; 4], mesh: u32) -> Setup4 {
    use std::arch::x86_64::*;
    let p = view.p;
    let tri = [
        p.triangles[ks[0] as usize],
        p.triangles[ks[1] as usize],
        p.triangles[ks[2] as usize],
        p.triangles[ks[3] as usize],
    ];
    let proj = p.proj.as_ptr() as *const f64;
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    let corner = |c: usize| {
        let v = _mm256_setr_epi64x(
            tri[0][c] as i64,
            tri[1][c] as i64,
            tri[2][c] as i64,
            tri[3][c] as i64,
        );
        let i = _mm256_add_epi64(_mm256_add_epi64(v, v), v);
        // SAFETY: the vertex indices were checked against the vertex count (`check_meshes`).
        unsafe {
            (
                _mm256_add_pd(_mm256_i64gather_pd::<8>(proj, i), _mm256_set1_pd(view.ox)),
                _mm256_add_pd(
                    _mm256_i64gather_pd::<8>(proj.add(1), i),
                    _mm256_set1_pd(view.oy),
                ),
                _mm256_i64gather_pd::<8>(proj.add(2), i),
                v,
            )
        }
    };
    let c = [corner(0), corner(1), corner(2)];
    let zero = _mm256_setzero_pd();
    let front = _mm256_movemask_pd(_mm256_and_pd(
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GT_OQ>(c[0].2, zero),
            _mm256_cmp_pd::<_CMP_GT_OQ>(c[1].2, zero),
        ),
        _mm256_cmp_pd::<_CMP_GT_OQ>(c[2].2, zero),
    )) as u32;
    let min3 = |a: __m256d, b: __m256d, c: __m256d| _mm256_min_pd(_mm256_min_pd(a, b), c);
    let max3 = |a: __m256d, b: __m256d, c: __m256d| _mm256_max_pd(_mm256_max_pd(a, b), c);
    let half = _mm256_set1_pd(0.5);
    let minus_one = _mm256_set1_pd(-1.0);
    // Per lane, the first and last pixel index along one axis whose centre (+½) the triangle's
    // extent along that axis (coordinates a, b, c) can cover, clamped to 0..=limit − 1.
    let span = |a: __m256d, b: __m256d, c: __m256d, limit: f64| {
        let lo = _mm256_ceil_pd(_mm256_max_pd(_mm256_sub_pd(min3(a, b, c), half), minus_one));
        let hi = _mm256_floor_pd(_mm256_min_pd(
            _mm256_sub_pd(max3(a, b, c), half),
            _mm256_set1_pd(limit),
        ));
        (
            _mm256_max_pd(lo, zero),
            _mm256_min_pd(hi, _mm256_set1_pd(limit - 1.0)),
        )
    };
    let (x0, x1) = span(c[0].0, c[1].0, c[2].0, w);
    let (y0, y1) = span(c[0].1, c[1].1, c[2].1, h);
    let boxed = _mm256_and_pd(
        _mm256_cmp_pd::<_CMP_LE_OQ>(x0, x1),
        _mm256_cmp_pd::<_CMP_LE_OQ>(y0, y1),
    );
    let area = _mm256_sub_pd(
        _mm256_mul_pd(_mm256_sub_pd(c[1].0, c[0].0), _mm256_sub_pd(c[2].1, c[0].1)),
        _mm256_mul_pd(_mm256_sub_pd(c[1].1, c[0].1), _mm256_sub_pd(c[2].0, c[0].0)),
    );
    let cull = _mm256_setr_pd(
        view.cull_local(ks[0] as usize),
        view.cull_local(ks[1] as usize),
        view.cull_local(ks[2] as usize),
        view.cull_local(ks[3] as usize),
    );
    let signbit = _mm256_set1_pd(-0.0);
    let abs_area = _mm256_andnot_pd(signbit, area);
    let fine = _mm256_and_pd(
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(area, zero),
            _mm256_cmp_pd::<_CMP_LT_OQ>(abs_area, _mm256_set1_pd(f64::INFINITY)),
        ),
        _mm256_cmp_pd::<_CMP_NGT_UQ>(_mm256_mul_pd(area, cull), zero),
    );
    let ok = _mm256_movemask_pd(_mm256_and_pd(boxed, fine)) as u32;
    let sign = _mm256_or_pd(_mm256_and_pd(area, signbit), _mm256_set1_pd(1.0));
    let wide = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_sub_pd(x1, x0), _mm256_set1_pd(NARROW));
    let mut out = Setup4 {
        ok,
        front,
        mesh,
        base: view.base,
        ks,
        ..Setup4::default()
    };
    // SAFETY: unaligned stores of four lanes into arrays of four.
    let st = |v: __m256d, to: &mut [f64; 4]| unsafe { _mm256_storeu_pd(to.as_mut_ptr(), v) };
    let mut ea = [zero; 3];
    let mut eb = [zero; 3];
    for i in 0..3 {
        let (pp, qq) = (&c[(i + 1) % 3], &c[(i + 2) % 3]);
        // swap = q.key < p.key
        let swap = _mm256_castsi256_pd(_mm256_cmpgt_epi64(pp.3, qq.3));
        let lo_x = _mm256_blendv_pd(pp.0, qq.0, swap);
        let lo_y = _mm256_blendv_pd(pp.1, qq.1, swap);
        let hi_x = _mm256_blendv_pd(qq.0, pp.0, swap);
        let hi_y = _mm256_blendv_pd(qq.1, pp.1, swap);
        let s = _mm256_xor_pd(sign, _mm256_and_pd(swap, signbit));
        let a = _mm256_xor_pd(_mm256_sub_pd(hi_y, lo_y), signbit);
        let b = _mm256_sub_pd(hi_x, lo_x);
        let cc = _mm256_sub_pd(
            _mm256_xor_pd(_mm256_mul_pd(a, lo_x), signbit),
            _mm256_mul_pd(b, lo_y),
        );
        let (a, b, cc) = (
            _mm256_mul_pd(s, a),
            _mm256_mul_pd(s, b),
            _mm256_mul_pd(s, cc),
        );
        let inv_a = _mm256_and_pd(wide, _mm256_div_pd(_mm256_set1_pd(1.0), a));
        let owns = _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_GT_OQ>(a, zero),
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_EQ_OQ>(a, zero),
                _mm256_cmp_pd::<_CMP_GT_OQ>(b, zero),
            ),
        );
        out.owns[i] = _mm256_movemask_pd(owns) as u32;
        st(a, &mut out.a[i]);
        st(b, &mut out.b[i]);
        st(cc, &mut out.c[i]);
        st(inv_a, &mut out.inv_a[i]);
        (ea[i], eb[i]) = (a, b);
    }
    let inv = _mm256_div_pd(_mm256_set1_pd(1.0), abs_area);
    let (d1, d2) = (_mm256_sub_pd(c[1].2, c[0].2), _mm256_sub_pd(c[2].2, c[0].2));
    let qx = _mm256_mul_pd(
        _mm256_add_pd(_mm256_mul_pd(ea[1], d1), _mm256_mul_pd(ea[2], d2)),
        inv,
    );
    let qy = _mm256_mul_pd(
        _mm256_add_pd(_mm256_mul_pd(eb[1], d1), _mm256_mul_pd(eb[2], d2)),
        inv,
    );
    let q0 = _mm256_sub_pd(
        _mm256_sub_pd(c[0].2, _mm256_mul_pd(qx, c[0].0)),
        _mm256_mul_pd(qy, c[0].1),
    );
    // The kept lanes' box is of integers in [0, 2²⁰): exact in i32.
    // SAFETY: unaligned stores of four lanes into arrays of four.
    let sti = |v: __m256d, to: &mut [i32; 4]| unsafe {
        _mm_storeu_si128(to.as_mut_ptr() as *mut __m128i, _mm256_cvttpd_epi32(v))
    };
    sti(x0, &mut out.x0);
    sti(x1, &mut out.x1);
    sti(y0, &mut out.y0);
    sti(y1, &mut out.y1);
    st(q0, &mut out.q0);
    st(qx, &mut out.qx);
    st(qy, &mut out.qy);
    for (corner, q) in c.iter().zip(&mut out.q) {
        st(corner.2, q);
    }
    st(abs_area, &mut out.area);
    out
}

/// Four setups of [`setup4_avx2`], lane-major, and which lanes hold one.
#[cfg(target_arch = "x86_64")]
#[derive(Default)]
struct Setup4 {
    /// Lanes whose setup covers a pixel centre and is kept (bit per lane).
    ok: u32,
    /// Lanes whose triangle lies in front of the near plane (the others need clipping).
    front: u32,
    mesh: u32,
    base: u32,
    ks: [u32; 4],
    /// The pixel box, valid in the kept lanes.
    x0: [i32; 4],
    x1: [i32; 4],
    y0: [i32; 4],
    y1: [i32; 4],
    a: [[f64; 4]; 3],
    b: [[f64; 4]; 3],
    c: [[f64; 4]; 3],
    inv_a: [[f64; 4]; 3],
    owns: [u32; 3],
    q0: [f64; 4],
    qx: [f64; 4],
    qy: [f64; 4],
    q: [[f64; 4]; 3],
    area: [f64; 4],
}

#[cfg(target_arch = "x86_64")]
impl Setup4 {
    #[inline(always)]
    fn get(&self, l: usize) -> Setup {
        Setup {
            id: self.base + self.ks[l],
            mesh: self.mesh,
            clipped: false,
            x0: self.x0[l],
            x1: self.x1[l],
            y0: self.y0[l],
            y1: self.y1[l],
            // Written out: `[0, 1, 2].map` is not inlined and stalls on store forwarding.
            edges: [self.edge(0, l), self.edge(1, l), self.edge(2, l)],
            q0: self.q0[l],
            qx: self.qx[l],
            qy: self.qy[l],
            q: [self.q[0][l], self.q[1][l], self.q[2][l]],
            area: self.area[l],
        }
    }

    #[inline(always)]
    fn edge(&self, i: usize, l: usize) -> Edge {
        Edge {
            a: self.a[i][l],
            inv_a: self.inv_a[i][l],
            b: self.b[i][l],
            c: self.c[i][l],
            owns_ties: self.owns[i] >> l & 1 == 1,
        }
    }
}

/// One band of rows and its slices of the output arrays.
struct Band<'a> {
    y0: u32,
    triangles: &'a [u32],
    hit: &'a mut [u32],
    depth: &'a mut [f32],
    barycentric: &'a mut [[f32; 3]],
    attributes: &'a mut [f32],
}

struct Resolve<'a> {
    camera: &'a Intrinsics,
    roi: Roi,
    dirty: Option<[i32; 4]>,
    offsets: &'a [u32],
    meshes: &'a [Posed<'a>],
    channels: usize,
}

impl Band<'_> {
    /// Reset the band's part of the rectangle a previous render wrote to background.
    fn clear(&mut self, stale: Option<[i32; 4]>, w: usize, channels: usize) {
        let Some([x0, y0, x1, y1]) = stale else {
            return;
        };
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        for y in y0.max(b0)..=y1.min(b1) {
            let r = (y - b0) as usize * w;
            let (a, b) = (r + x0 as usize, r + x1 as usize + 1);
            self.hit[a..b].fill(0);
            self.depth[a..b].fill(0.0);
            if !self.barycentric.is_empty() {
                self.barycentric[a..b].fill([0.0; 3]);
            }
            if channels > 0 {
                self.attributes[a * channels..b * channels].fill(f32::NAN);
            }
        }
    }

    /// Coverage and z-buffer; leaves `1 + setup index` in `hit` and `1/z` in `depth`.
    #[inline(always)]
    fn rasterize(&mut self, setups: &[Setup], w: usize) {
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        for &si in self.triangles {
            rasterize_setup::<false>(&setups[si as usize], si, b0, b1, w, self.hit, self.depth);
        }
    }

    /// Replace setup indices by triangle ids and compute depth, barycentrics and attributes.
    #[inline(always)]
    fn resolve(&mut self, setups: &[Setup], ctx: &Resolve<'_>, w: usize) {
        // Only the rectangle the triangles touched can hold anything.
        let Some([x0, y0, x1, y1]) = ctx.dirty else {
            return;
        };
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        // Nested loops: the pixel's column and row without a division by the width.
        for (row, i0) in (y0.max(b0)..=y1.min(b1)).map(|y| (y, (y - b0) as usize * w)) {
            for col in x0..=x1 {
                let i = i0 + col as usize;
                self.resolve_pixel(setups, ctx, i, (col, row));
            }
        }
    }

    /// [`Band::resolve`] of window pixel `i`, at column `col`, row `row` of the window.
    #[inline(always)]
    fn resolve_pixel(
        &mut self,
        setups: &[Setup],
        ctx: &Resolve<'_>,
        i: usize,
        (col, row): (i32, i32),
    ) {
        let k = ctx.camera;
        let nc = ctx.channels;
        {
            let h = &mut self.hit[i];
            if *h == 0 {
                return;
            }
            let s = &setups[*h as usize - 1];
            *h = s.id + 1;
            let p = &ctx.meshes[s.mesh as usize];
            let tri = p.triangles[(s.id - ctx.offsets[s.mesh as usize]) as usize];
            let (x, y) = (col as f64 + 0.5, row as f64 + 0.5);
            let (l, z) = if s.clipped {
                // The piece's corners are not the triangle's: intersect the pixel's ray with the
                // triangle in camera space instead.
                let d = [
                    (ctx.roi.x as f64 + x - k.cx) / k.fx,
                    (ctx.roi.y as f64 + y - k.cy) / k.fy,
                    1.0,
                ];
                let [a, b, c] = tri.map(|v| &p.cam[v as usize]);
                // A ray grazing the plane (rounding): keep the z-buffer depth and the centroid.
                intersect(&d, a, b, c).unwrap_or(([1.0 / 3.0; 3], 1.0 / self.depth[i] as f64))
            } else {
                // Perspective-correct barycentrics from the screen-space ones β_i = G_i / |D|:
                // λ_i = β_i q_i / Σ β_j q_j with q = 1/z, and 1/z = Σ β_j q_j (Heckbert &
                // Moreton, "Interpolation for polygon texture mapping and shading", 1991).
                let g = s.edges.map(|e| e.a * x + e.row(y));
                let wq = [g[0] * s.q[0], g[1] * s.q[1], g[2] * s.q[2]];
                let sum = wq[0] + wq[1] + wq[2];
                let inv = 1.0 / sum;
                ([wq[0] * inv, wq[1] * inv, wq[2] * inv], s.area * inv)
            };
            self.depth[i] = z as f32;
            if !self.barycentric.is_empty() {
                self.barycentric[i] = [l[0] as f32, l[1] as f32, l[2] as f32];
            }
            if nc > 0
                && let Some(attr) = &p.attributes
            {
                let out = &mut self.attributes[i * nc..(i + 1) * nc];
                let [v0, v1, v2] = tri.map(|v| v as usize * nc);
                for (c, o) in out.iter_mut().enumerate() {
                    *o = (l[0] * attr[v0 + c] + l[1] * attr[v1 + c] + l[2] * attr[v2 + c]) as f32;
                }
            }
        }
    }
}

/// The one-band path of [`rasterize_window`]: each candidate triangle is set up and rasterized at
/// once, in scene order (the order the banded path keeps too), and only the setups that won a
/// pixel are kept in `setups` for the resolve pass. Returns the rectangle they cover. As
/// [`avx2_dispatch`], with 256-bit rows of four columns in the AVX2 build.
fn rasterize_fused(
    scene: &PosedScene<'_>,
    roi: Roi,
    band: &mut Band<'_>,
    setups: &mut Vec<Setup>,
    cand: &mut Vec<u32>,
) -> Option<[i32; 4]> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx,avx2,bmi1,bmi2,lzcnt,popcnt")]
        fn avx2(
            scene: &PosedScene<'_>,
            roi: Roi,
            band: &mut Band<'_>,
            setups: &mut Vec<Setup>,
            cand: &mut Vec<u32>,
        ) -> Option<[i32; 4]> {
            rasterize_fused_body::<true>(scene, roi, band, setups, cand)
        }
        if has_avx2() {
            // SAFETY: the CPU has these features (checked just above).
            return unsafe { avx2(scene, roi, band, setups, cand) };
        }
    }
    rasterize_fused_body::<false>(scene, roi, band, setups, cand)
}

/// `AVX`: built for AVX2, and called only where the CPU has it.
#[inline(always)]
fn rasterize_fused_body<const AVX: bool>(
    scene: &PosedScene<'_>,
    roi: Roi,
    band: &mut Band<'_>,
    setups: &mut Vec<Setup>,
    cand: &mut Vec<u32>,
) -> Option<[i32; 4]> {
    let (w, rows) = (roi.width as usize, roi.height as i32);
    let (ox, oy) = (
        scene.camera.cx - roi.x as f64,
        scene.camera.cy - roi.y as f64,
    );
    let mut dirty = [i32::MAX, i32::MAX, i32::MIN, i32::MIN];
    let mut pieces = Vec::new();
    // Inlined into the loop below, so that the setup's fields stay in registers.
    #[inline(always)]
    fn keep<const AVX: bool>(
        s: &Setup,
        band: &mut Band<'_>,
        (w, rows): (usize, i32),
        setups: &mut Vec<Setup>,
        dirty: &mut [i32; 4],
    ) {
        let si = setups.len() as u32;
        if rasterize_setup::<AVX>(s, si, 0, rows - 1, w, band.hit, band.depth) {
            *dirty = [
                dirty[0].min(s.x0),
                dirty[1].min(s.y0),
                dirty[2].max(s.x1),
                dirty[3].max(s.y1),
            ];
            setups.push(*s);
        }
    }
    for (mi, p) in scene.meshes.iter().enumerate() {
        let base = scene.offsets[mi];
        let view = View {
            p,
            ox,
            oy,
            roi,
            base,
        };
        candidates::<AVX>(&view, cand);
        #[cfg(not(target_arch = "x86_64"))]
        let rest: &[u32] = cand;
        #[cfg(target_arch = "x86_64")]
        let rest: &[u32] = if !AVX {
            cand
        } else {
            // Four candidates set up at a time, then rasterized one by one in scene order.
            let mut chunks = cand.chunks_exact(4);
            for chunk in &mut chunks {
                let ks = [chunk[0], chunk[1], chunk[2], chunk[3]];
                // SAFETY: `AVX` is only set in the AVX2 build, run where the CPU has AVX2.
                let four = unsafe { setup4_avx2(&view, ks, mi as u32) };
                for (lane, &k) in ks.iter().enumerate() {
                    if four.front >> lane & 1 == 1 {
                        if four.ok >> lane & 1 == 1 {
                            keep::<AVX>(&four.get(lane), band, (w, rows), setups, &mut dirty);
                        }
                    } else {
                        let tri = &p.triangles[k as usize];
                        let in_front = tri.map(|v| p.proj[v as usize][2] > 0.0);
                        setup_clipped(&view, tri, in_front, (base + k, mi as u32), &mut |s| {
                            pieces.push(s)
                        });
                        for s in pieces.drain(..) {
                            keep::<AVX>(&s, band, (w, rows), setups, &mut dirty);
                        }
                    }
                }
            }
            chunks.remainder()
        };
        for &k in rest {
            let tri = &p.triangles[k as usize];
            let ids = (base + k, mi as u32);
            let in_front = tri.map(|v| p.proj[v as usize][2] > 0.0);
            if in_front[0] & in_front[1] & in_front[2] {
                let c = tri.map(|v| view.corner(v));
                if let Some(s) = setup_piece(c, (ids.0, ids.1, false), roi, view.cull(ids.0)) {
                    keep::<AVX>(&s, band, (w, rows), setups, &mut dirty);
                }
            } else {
                setup_clipped(&view, tri, in_front, ids, &mut |s| pieces.push(s));
                for s in pieces.drain(..) {
                    keep::<AVX>(&s, band, (w, rows), setups, &mut dirty);
                }
            }
        }
    }
    (dirty[0] <= dirty[2]).then_some(dirty)
}

avx2_dispatch!(
    /// The resolve pass of one band.
    fn resolve_band(band: &mut Band<'_>, setups: &[Setup], ctx: &Resolve<'_>, w: usize) =>
        resolve_band_body
);

#[inline(always)]
fn resolve_band_body(band: &mut Band<'_>, setups: &[Setup], ctx: &Resolve<'_>, w: usize) {
    band.resolve(setups, ctx, w);
}

avx2_dispatch!(
    /// All the work of one band of the banded (parallel) path.
    fn band_work(
        band: &mut Band<'_>,
        stale: Option<[i32; 4]>,
        setups: &[Setup],
        ctx: &Resolve<'_>,
        w: usize,
    ) => band_work_body
);

#[inline(always)]
fn band_work_body(
    band: &mut Band<'_>,
    stale: Option<[i32; 4]>,
    setups: &[Setup],
    ctx: &Resolve<'_>,
    w: usize,
) {
    band.clear(stale, w, ctx.channels);
    band.rasterize(setups, w);
    band.resolve(setups, ctx, w);
}

avx2_dispatch!(
    /// Set up the triangles `chunk` (global ids from `first`) of the banded path into `out`.
    fn setup_chunk(
        view: &View<'_, '_>,
        chunk: &[[u32; 3]],
        first: u32,
        mesh: u32,
        out: &mut Vec<Setup>,
    ) => setup_chunk_body
);

#[inline(always)]
fn setup_chunk_body(
    view: &View<'_, '_>,
    chunk: &[[u32; 3]],
    first: u32,
    mesh: u32,
    out: &mut Vec<Setup>,
) {
    for (k, tri) in chunk.iter().enumerate() {
        if is_candidate(view, tri, view.cull(first + k as u32)) {
            setup_triangle(view, tri, (first + k as u32, mesh), &mut |s| out.push(s));
        }
    }
}

/// Rasterize setup `si` into the z-buffer of the rows `b0 ..= b1` (`hit` and `depth` hold those
/// rows, `w` pixels each): `hit` gets `1 + si` and `depth` the `1/z` where it is nearer. Returns
/// whether it won any pixel.
#[inline(always)]
fn rasterize_setup<const AVX: bool>(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    // Four-column rows need a window at least four wide; narrower ones take the span path.
    if ((s.x1 - s.x0) as f64) <= NARROW && w >= 4 {
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: `AVX` is only set in the AVX2 build, run where the CPU has AVX2.
            return unsafe { rasterize_narrow_avx(s, si, b0, b1, w, hit, depth) };
        }
        return rasterize_narrow(s, si, b0, b1, w, hit, depth);
    }
    let mut won = false;
    for y in s.y0.max(b0)..=s.y1.min(b1) {
        let py = y as f64 + 0.5;
        let qrow = s.q0 + s.qy * py;
        let base = (y - b0) as usize * w;
        let Some((lo, hi)) = s.span(py) else { continue };
        let depth = &mut depth[base + lo as usize..=base + hi as usize];
        let hit = &mut hit[base + lo as usize..=base + hi as usize];
        let mut px = lo as f64 + 0.5;
        // Branch-free z-test: which layer wins is data-dependent, so a branch would be
        // mispredicted at every change of surface.
        for (d, h) in depth.iter_mut().zip(hit.iter_mut()) {
            let q = (qrow + s.qx * px) as f32;
            let closer = q > *d;
            *d = if closer { q } else { *d };
            *h = if closer { si + 1 } else { *h };
            px += 1.0;
        }
        // Whether this row won anything, for the fused path (dead code in the banded one).
        won |= hit.contains(&(si + 1));
    }
    won
}

/// [`rasterize_setup`] for a setup at most four columns wide: every row tests the four columns
/// `xs .. xs + 4` (starting at most four before the row's end, so that they lie in the row),
/// masked to the setup's columns, each centre exactly, and z-tests them, all without branches
/// (the trip counts and which pixels win are random from one tiny triangle to the next). The
/// covered columns are exactly those [`Setup::span`] would return (see there). The products
/// `a·x` and `qx·x` do not depend on the row and are formed once: `a·x + row` rounds the same
/// product as the scalar path does. SSE2 (part of the x86-64 baseline) evaluates two columns per
/// instruction with the same IEEE operations in the same order as the scalar version, so both
/// give bit-identical results.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn rasterize_narrow(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    use std::arch::x86_64::*;
    let Some((xs, y0, y1)) = narrow_rows(s, b0, b1, w, hit, depth) else {
        return false;
    };
    // SAFETY: SSE2 is always available on x86-64; the loads and stores are of four elements
    // inside `hit` / `depth` (checked by `narrow_rows`), unaligned.
    unsafe {
        let x = xs as f64 + 0.5;
        let px = [_mm_set_pd(x + 1.0, x), _mm_set_pd(x + 3.0, x + 2.0)];
        let zero = _mm_setzero_pd();
        let ax = s.edges.map(|e| {
            let a = _mm_set1_pd(e.a);
            [_mm_mul_pd(a, px[0]), _mm_mul_pd(a, px[1])]
        });
        let ties = s
            .edges
            .map(|e| _mm_castsi128_pd(_mm_set1_epi32(-(e.owns_ties as i32))));
        let qx = _mm_set1_pd(s.qx);
        let qxpx = [_mm_mul_pd(qx, px[0]), _mm_mul_pd(qx, px[1])];
        let in_cols = narrow_columns(s, xs);
        let id = _mm_set1_epi32((si + 1) as i32);
        let mut won = _mm_setzero_ps();
        for y in y0..=y1 {
            let py = y as f64 + 0.5;
            let mut inside = [_mm_castsi128_pd(_mm_set1_epi32(-1)); 2];
            for e in 0..3 {
                let r = _mm_set1_pd(s.edges[e].row(py));
                for half in 0..2 {
                    let v = _mm_add_pd(ax[e][half], r);
                    let ok = _mm_or_pd(
                        _mm_cmpgt_pd(v, zero),
                        _mm_and_pd(_mm_cmpeq_pd(v, zero), ties[e]),
                    );
                    inside[half] = _mm_and_pd(inside[half], ok);
                }
            }
            let qrow = _mm_set1_pd(s.q0 + s.qy * py);
            // `cvtpd2ps` rounds to nearest like `as f32`; the low halves hold the two values.
            let q = _mm_movelh_ps(
                _mm_cvtpd_ps(_mm_add_pd(qrow, qxpx[0])),
                _mm_cvtpd_ps(_mm_add_pd(qrow, qxpx[1])),
            );
            // 64-bit lane masks to 32-bit ones (both halves of each are equal: take the low
            // ones), cleared outside the setup's columns.
            let inside = _mm_and_ps(
                in_cols,
                _mm_shuffle_ps::<0b10_00_10_00>(_mm_castpd_ps(inside[0]), _mm_castpd_ps(inside[1])),
            );
            let at = (y - b0) as usize * w + xs as usize;
            won = _mm_or_ps(won, z_test_four(depth, hit, at, inside, q, id));
        }
        _mm_movemask_ps(won) != 0
    }
}

/// The first column and the rows of a narrow setup in band `b0 ..= b1` (`None` when it has no
/// row there), with the bounds the unchecked four-pixel accesses rely on checked once: every row's
/// four pixels, columns `xs .. xs + 4 ≤ w`, lie in `hit` and `depth`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn narrow_rows(
    s: &Setup,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &[u32],
    depth: &[f32],
) -> Option<(i32, i32, i32)> {
    let xs = s.x0.min(w as i32 - 4);
    let (y0, y1) = (s.y0.max(b0), s.y1.min(b1));
    if y0 > y1 {
        return None;
    }
    let last = (y1 - b0) as usize * w + xs as usize + 4;
    assert!(xs >= 0 && xs as usize + 4 <= w && last <= hit.len() && last <= depth.len());
    Some((xs, y0, y1))
}

/// The 32-bit lane mask of the columns `xs .. xs + 4` that lie in the setup's `x0 ..= x1`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn narrow_columns(s: &Setup, xs: i32) -> std::arch::x86_64::__m128 {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is always available on x86-64.
    unsafe {
        let cols = _mm_add_epi32(_mm_set1_epi32(xs), _mm_set_epi32(3, 2, 1, 0));
        _mm_castsi128_ps(_mm_andnot_si128(
            _mm_or_si128(
                _mm_cmplt_epi32(cols, _mm_set1_epi32(s.x0)),
                _mm_cmpgt_epi32(cols, _mm_set1_epi32(s.x1)),
            ),
            _mm_set1_epi32(-1),
        ))
    }
}

/// The branch-free z-test of four pixels at `at`: where `inside` and `q` is nearer than the
/// stored depth, store `q` and the triangle's `id`; returns the lanes that won.
///
/// # Safety
/// `at + 4` must not exceed `depth.len()` nor `hit.len()` (see [`narrow_rows`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn z_test_four(
    depth: &mut [f32],
    hit: &mut [u32],
    at: usize,
    inside: std::arch::x86_64::__m128,
    q: std::arch::x86_64::__m128,
    id: std::arch::x86_64::__m128i,
) -> std::arch::x86_64::__m128 {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is always available on x86-64; four elements inside `hit` / `depth` (the
    // caller's contract), unaligned.
    unsafe {
        let dp = depth.as_mut_ptr().add(at);
        let hp = hit.as_mut_ptr().add(at) as *mut __m128i;
        let d = _mm_loadu_ps(dp);
        let closer = _mm_and_ps(inside, _mm_cmpgt_ps(q, d));
        _mm_storeu_ps(
            dp,
            _mm_or_ps(_mm_and_ps(closer, q), _mm_andnot_ps(closer, d)),
        );
        let c = _mm_castps_si128(closer);
        let h = _mm_loadu_si128(hp);
        _mm_storeu_si128(
            hp,
            _mm_or_si128(_mm_and_si128(c, id), _mm_andnot_si128(c, h)),
        );
        closer
    }
}

/// [`rasterize_narrow`] with AVX: the four columns in one 256-bit register, the same IEEE
/// operations in the same order (the ordered, quiet `>` and `==` compares decide as SSE2's), so
/// bit-identical results.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
fn rasterize_narrow_avx(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    use std::arch::x86_64::*;
    let Some((xs, y0, y1)) = narrow_rows(s, b0, b1, w, hit, depth) else {
        return false;
    };
    let x = xs as f64 + 0.5;
    let px = _mm256_set_pd(x + 3.0, x + 2.0, x + 1.0, x);
    let zero = _mm256_setzero_pd();
    let ax = s.edges.map(|e| _mm256_mul_pd(_mm256_set1_pd(e.a), px));
    let ties = s
        .edges
        .map(|e| _mm256_castsi256_pd(_mm256_set1_epi64x(-(e.owns_ties as i64))));
    let qxpx = _mm256_mul_pd(_mm256_set1_pd(s.qx), px);
    let in_cols = narrow_columns(s, xs);
    let id = _mm_set1_epi32((si + 1) as i32);
    let mut won = _mm_setzero_ps();
    for y in y0..=y1 {
        let py = y as f64 + 0.5;
        let mut inside = _mm256_castsi256_pd(_mm256_set1_epi32(-1));
        for e in 0..3 {
            let v = _mm256_add_pd(ax[e], _mm256_set1_pd(s.edges[e].row(py)));
            let ok = _mm256_or_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(v, zero),
                _mm256_and_pd(_mm256_cmp_pd::<_CMP_EQ_OQ>(v, zero), ties[e]),
            );
            inside = _mm256_and_pd(inside, ok);
        }
        // Rounds to nearest like `as f32`.
        let q = _mm256_cvtpd_ps(_mm256_add_pd(_mm256_set1_pd(s.q0 + s.qy * py), qxpx));
        let inside = _mm_and_ps(
            in_cols,
            _mm_shuffle_ps::<0b10_00_10_00>(
                _mm_castpd_ps(_mm256_castpd256_pd128(inside)),
                _mm_castpd_ps(_mm256_extractf128_pd::<1>(inside)),
            ),
        );
        let at = (y - b0) as usize * w + xs as usize;
        // SAFETY: the four pixels at `at` lie in `hit` / `depth` (checked by `narrow_rows`).
        won = _mm_or_ps(won, unsafe { z_test_four(depth, hit, at, inside, q, id) });
    }
    _mm_movemask_ps(won) != 0
}

/// [`rasterize_narrow`] on other targets.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn rasterize_narrow(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    let xs = s.x0.min(w as i32 - 4);
    let mut won = false;
    for y in s.y0.max(b0)..=s.y1.min(b1) {
        let py = y as f64 + 0.5;
        let r = [s.edges[0].row(py), s.edges[1].row(py), s.edges[2].row(py)];
        let qrow = s.q0 + s.qy * py;
        let base = (y - b0) as usize * w;
        for x in xs..xs + 4 {
            let px = x as f64 + 0.5;
            let inside = (x >= s.x0)
                & (x <= s.x1)
                & s.edges[0].inside_nb(px, r[0])
                & s.edges[1].inside_nb(px, r[1])
                & s.edges[2].inside_nb(px, r[2]);
            let q = (qrow + s.qx * px) as f32;
            let i = base + x as usize;
            let closer = inside & (q > depth[i]);
            depth[i] = std::hint::select_unpredictable(closer, q, depth[i]);
            hit[i] = std::hint::select_unpredictable(closer, si + 1, hit[i]);
            won |= closer;
        }
    }
    won
}

impl Setup {
    /// The inclusive column range of this row (centre ordinate `py`) whose pixel centres pass all
    /// three edge tests, or `None`. Each edge test is monotone along the row (the rounded
    /// `a·x + row` is monotone in x), so the covered pixels form an interval; it is bracketed
    /// analytically and its ends confirmed with the exact per-pixel test, which therefore alone
    /// decides coverage.
    #[inline(always)]
    fn span(&self, py: f64) -> Option<(i32, i32)> {
        let rows = [
            self.edges[0].row(py),
            self.edges[1].row(py),
            self.edges[2].row(py),
        ];
        let inside = |x: i32| {
            let px = x as f64 + 0.5;
            self.edges.iter().zip(&rows).all(|(e, &r)| e.inside(px, r))
        };
        if ((self.x1 - self.x0) as f64) <= NARROW {
            let (mut lo, mut hi) = (self.x0, self.x1);
            while lo <= hi && !inside(lo) {
                lo += 1;
            }
            while hi >= lo && !inside(hi) {
                hi -= 1;
            }
            return (lo <= hi).then_some((lo, hi));
        }
        let (mut lo, mut hi) = (self.x0 as f64, self.x1 as f64);
        for (e, &r) in self.edges.iter().zip(&rows) {
            // Truncation toward zero is within one of floor / ceil; the margin of one more
            // column on each side is trimmed by the exact test below.
            if e.a > 0.0 {
                lo = lo.max((-r * e.inv_a - 0.5).clamp(-1e9, 1e9) as i32 as f64 - 1.0);
            } else if e.a < 0.0 {
                hi = hi.min((-r * e.inv_a - 0.5).clamp(-1e9, 1e9) as i32 as f64 + 1.0);
            } else if !(r > 0.0 || (r == 0.0 && e.owns_ties)) {
                return None;
            }
        }
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return None;
        }
        let (mut lo, mut hi) = (lo.max(self.x0 as f64) as i32, hi.min(self.x1 as f64) as i32);
        while lo <= hi && !inside(lo) {
            lo += 1;
        }
        while hi >= lo && !inside(hi) {
            hi -= 1;
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// Intersect the ray `s·d` (camera centre at the origin, `d.z = 1`) with triangle `abc`: the
/// barycentric weights of `a, b, c` at the intersection and its camera z.
#[inline]
fn intersect(d: &[f64; 3], a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> Option<([f64; 3], f64)> {
    let e1 = sub(b, a);
    let e2 = sub(c, a);
    let pvec = cross(d, &e2);
    let det = dot(&e1, &pvec);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let tvec = [-a[0], -a[1], -a[2]];
    let l1 = dot(&tvec, &pvec) * inv;
    let qvec = cross(&tvec, &e1);
    let l2 = dot(d, &qvec) * inv;
    let s = dot(&e2, &qvec) * inv;
    Some(([1.0 - l1 - l2, l1, l2], s * d[2]))
}

#[inline(always)]
fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    /// Set to run the x86-64 baseline builds of the hot loops on an AVX2 machine (the results
    /// are bit-identical either way; `baseline_and_avx2_builds_agree` checks it).
    pub(crate) static BASELINE_ONLY: std::sync::atomic::AtomicBool =
        std::sync::atomic::AtomicBool::new(false);

    fn bits(r: &Render) -> (Vec<u32>, Vec<u32>, Vec<u32>, Vec<u32>) {
        (
            r.hit.clone(),
            r.depth.iter().map(|x| x.to_bits()).collect(),
            r.barycentric
                .iter()
                .flatten()
                .map(|x| x.to_bits())
                .collect(),
            r.attributes.iter().map(|x| x.to_bits()).collect(),
        )
    }

    #[test]
    fn baseline_and_avx2_builds_agree() {
        // Tiny and large triangles at random (a fixed LCG), some crossing the near plane, in
        // random windings, with attributes; a crop (the fused one-band path) and the full image
        // (banded, in parallel when the pool has threads).
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut rand = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut vertices = Vec::new();
        for i in 0..6000 {
            let size = if i % 50 == 0 { 3.0 } else { 0.05 };
            let c = [rand() * 8.0 - 4.0, rand() * 6.0 - 3.0, 6.0 + rand() * 4.0];
            vertices.push([
                c[0] + size * (rand() - 0.5),
                c[1] + size * (rand() - 0.5),
                if i % 997 == 0 { -1.0 } else { c[2] },
            ]);
        }
        let triangles: Vec<[u32; 3]> = (0..vertices.len() as u32 / 3)
            .map(|t| [3 * t, 3 * t + 1 + (t & 1), 3 * t + 2 - (t & 1)])
            .collect();
        let attrs: Vec<f64> = (0..vertices.len() * 2).map(|_| rand()).collect();
        let pose = Pose::new(
            Rotation3::from_euler_angles(0.1, -0.2, 0.3),
            Vector3::new(0.0, 0.0, 0.5),
        );
        let mesh = SceneMesh {
            vertices: &vertices,
            triangles: &triangles,
            pose,
            attributes: Some(Attributes::f64(&attrs, 2)),
        };
        // A closed sphere with inconsistent file winding, in front of the camera: the culled
        // path (rendered once before, so that its windings are known).
        let sphere = incusreg_mesh::shapes::icosphere(3);
        let tilted: Vec<[u32; 3]> = sphere
            .triangles
            .iter()
            .enumerate()
            .map(|(i, t)| if i % 3 == 0 { [t[0], t[2], t[1]] } else { *t })
            .collect();
        let ball = SceneMesh {
            vertices: &sphere.vertices,
            triangles: &tilted,
            pose: Pose::new(
                Rotation3::from_euler_angles(0.4, 0.2, -0.3),
                Vector3::new(0.3, 0.1, 7.0),
            ),
            attributes: Some(Attributes::f64(&attrs[..sphere.vertices.len() * 2], 2)),
        };
        let camera = Intrinsics::new(400.0, 400.0, 200.0, 150.0, 400, 300).unwrap();
        for roi in [
            Some(Roi::new(150, 100, 64, 64)),
            Some(Roi::new(7, 9, 3, 40)),
            Some(Roi::new(180, 140, 64, 64)),
            None,
        ] {
            let run = |baseline: bool| {
                BASELINE_ONLY.store(baseline, std::sync::atomic::Ordering::Relaxed);
                render(&[mesh, ball], &camera, roi, RenderOptions::visibility()).unwrap();
                let r = render(&[mesh, ball], &camera, roi, RenderOptions::default()).unwrap();
                BASELINE_ONLY.store(false, std::sync::atomic::Ordering::Relaxed);
                r
            };
            let (fast, base) = (run(false), run(true));
            assert!(fast.covered() > 100, "{roi:?}: the scene is seen");
            assert!(bits(&fast) == bits(&base), "{roi:?}: the builds differ");
        }
    }

    /// The number of setups the last render on this thread kept for its resolve.
    fn kept() -> usize {
        SCRATCH.with(|s| s.borrow().len())
    }

    #[test]
    fn back_faces_of_a_closed_mesh_are_culled_from_the_second_render_on() {
        // A sphere of 1280 faces, every fourth reversed in the file, filling most of a crop.
        let sphere = incusreg_mesh::shapes::icosphere(3);
        let triangles: Vec<[u32; 3]> = sphere
            .triangles
            .iter()
            .enumerate()
            .map(|(i, t)| if i % 4 == 0 { [t[0], t[2], t[1]] } else { *t })
            .collect();
        let camera = Intrinsics::new(150.0, 150.0, 32.0, 32.0, 64, 64).unwrap();
        let mirror = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
        ));
        for (rotation, z, culls) in [
            (Rotation3::from_euler_angles(0.1, 0.3, 0.0), 6.0, true),
            (Rotation3::from_euler_angles(1.2, -0.4, 2.0), 4.0, true),
            // A mirrored pose (det R = −1) turns the outward winding inward on screen.
            (mirror, 5.0, true),
            // The camera inside the sphere (vertices behind it): the inside is what is seen.
            (Rotation3::identity(), 0.0, false),
        ] {
            let mesh = SceneMesh {
                vertices: &sphere.vertices,
                triangles: &triangles,
                pose: Pose::new(rotation, Vector3::new(0.02, -0.01, z)),
                attributes: None,
            };
            crate::facing::tests::clear_cache();
            let plain = render(&[mesh], &camera, None, RenderOptions::default()).unwrap();
            let all = kept();
            let culled = render(&[mesh], &camera, None, RenderOptions::default()).unwrap();
            let front = kept();
            if culls {
                // Without culling the far side also wins pixels before the near side
                // overwrites them (scene order is not depth order); with it, only the near
                // side is set up.
                assert!(front * 10 < all * 7, "z {z}: {front} of {all} setups kept");
            } else {
                assert_eq!(front, all, "z {z}: nothing culled");
                assert_eq!(culled.covered(), 64 * 64);
            }
            assert!(culled.covered() > 1000);
            assert_eq!(plain.face_ids(), culled.face_ids(), "z {z}");
            assert_eq!(plain.depth(), culled.depth(), "z {z}");
            assert_eq!(plain.barycentric(), culled.barycentric(), "z {z}");
        }
    }
}
