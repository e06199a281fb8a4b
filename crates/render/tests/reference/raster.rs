//! FROZEN COPY of `src/raster.rs` as it was before the crop fast path (the single-band fused
//! setup + rasterization, the SSE2 four-column rows and `PosedScene`), kept only as the oracle of
//! `tests/fast_path_identity.rs`: every output of the library must stay bit-identical to it. Do
//! not edit it to follow the library; a deliberate change of the renderer's output is a change of
//! this oracle, made on purpose and said so.
#![allow(dead_code)]

// The rasterizer: meshes + poses + pinhole intrinsics → per-pixel visibility, depth,
// barycentric coordinates and perspective-correct attributes.
//
// Two passes per band of rows, run in parallel with rayon:
//
// 1. **Coverage and z-buffer.** Every triangle is projected once; a pixel belongs to it when its
//    centre `(i + 0.5, j + 0.5)` lies inside (the convention of `incusreg_pnp`). Edge functions
//    (Pineda, "A parallel algorithm for polygon rasterization", SIGGRAPH 1988) are evaluated in
//    f64 directly at each pixel centre (never accumulated), and each edge is always evaluated from
//    its lower-numbered vertex to its higher-numbered one, so two triangles sharing an edge compute
//    bit-identical values of opposite sign; with a top-left tie rule a pixel centre exactly on a
//    shared edge goes to exactly one of them (no cracks, no double coverage). Orientation is taken
//    from each triangle's projected signed area, so the winding of the file does not matter
//    (the shared meshes' winding is inconsistent). The z-buffer holds `1/z`, which is affine in
//    screen space (so it can be interpolated exactly as a plane), in f32: at 400–950 mm that
//    separates surfaces ≥ 0.03–0.06 µm apart.
// 2. **Resolve.** For each covered pixel the ray through its centre is intersected with its
//    triangle in f64 camera coordinates (Möller & Trumbore, "Fast, minimum storage ray/triangle
//    intersection", JGT 1997). The intersection's barycentric coordinates are the
//    perspective-correct ones, its z is the depth, and attributes interpolated with them are exact
//    for attributes affine over each triangle. Working in camera coordinates, not in the
//    screen-space `1/z` that GPUs interpolate, keeps full precision at f = 50,000 px, where the
//    depth varies by < 1 % over the object.
//
// Triangles crossing the near plane `z = Z_NEAR` are clipped in camera space before projection;
// a mesh entirely behind the camera simply covers nothing.

use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};
use rayon::prelude::*;

use incusreg_render::RenderError;

/// The near clipping plane, mm in front of the camera centre. Nothing the microscope images is
/// closer than a micrometre; it only guards the projection against division by ~0.
pub const Z_NEAR: f64 = 1e-3;

/// Triangles at most this many columns wide test each column instead of estimating the span.
const NARROW: f64 = 3.0;

/// `floor` for |x| < 2⁶², inlined (the libm call is not, on the x86-64 baseline).
#[inline(always)]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x { t - 1.0 } else { t }
}

#[inline(always)]
fn ceil(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t < x { t + 1.0 } else { t }
}

/// Rows per parallel band. Triangles of the ossicles at 400 mm are ~12 px tall, so a band of 32
/// rows re-visits few triangles, and 1080 rows still give 34 bands to balance over the cores.
const BAND_ROWS: u32 = 32;

/// Windows smaller than this many pixels render on the calling thread: a 64×64 crop costs less
/// than rayon's scheduling, and callers that render many crops parallelise over crops instead.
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
        .map_err(|e| RenderError::Camera(e.to_string()))?;
    let roi = roi.unwrap_or(Roi::full(camera.width, camera.height));
    roi.check_inside(camera.width, camera.height)?;

    let channels = check_meshes(meshes)?;
    let channels = if options.attributes { channels } else { 0 };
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

    let parallel = roi.len() >= PARALLEL_MIN_PIXELS && rayon::current_num_threads() > 1;
    let prepared: Vec<Prepared> = meshes
        .iter()
        .map(|m| Prepared::new(m, camera, roi, channels, parallel))
        .collect();

    // The per-triangle setups live in a per-thread scratch vector: callers rendering many crops
    // would otherwise pay an allocation, its page faults and its regrowth copies every time.
    let mut setups: Vec<Setup> = SCRATCH.with(|s| std::mem::take(&mut *s.borrow_mut()));
    setups.clear();
    for (mi, (m, p)) in meshes.iter().zip(&prepared).enumerate() {
        let base = offsets[mi];
        if parallel {
            let chunks: Vec<Vec<Setup>> = m
                .triangles
                .par_chunks(1024)
                .enumerate()
                .map(|(ci, chunk)| {
                    let mut out = Vec::new();
                    for (k, tri) in chunk.iter().enumerate() {
                        let id = base + (ci * 1024 + k) as u32;
                        setup_triangle(p, tri, (id, mi as u32), roi, &mut out);
                    }
                    out
                })
                .collect();
            setups.extend(chunks.into_iter().flatten());
        } else {
            for (k, tri) in m.triangles.iter().enumerate() {
                setup_triangle(p, tri, (base + k as u32, mi as u32), roi, &mut setups);
            }
        }
    }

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
    target.offsets = offsets;
    // Pixels outside last time's dirty rectangle are still background; only it needs clearing.
    let stale = target.dirty.take();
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
        offsets,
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
        stale,
        dirty: *dirty,
        offsets: &*offsets,
        prepared: &prepared,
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
        band.clear(ctx.stale, w, channels);
        band.rasterize(&setups, w);
        band.resolve(&setups, &ctx, w);
    };
    if parallel {
        bands.into_par_iter().for_each(work);
    } else {
        bands.into_iter().for_each(work);
    }

    SCRATCH.with(|s| *s.borrow_mut() = setups);
    Ok(())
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

/// A mesh's vertices in the camera frame and on the screen.
struct Prepared<'a> {
    triangles: &'a [[u32; 3]],
    /// Camera-frame positions (mm).
    cam: Vec<[f64; 3]>,
    /// Window-relative continuous pixel coordinates and `1/z`; meaningful only when
    /// `cam[i][2] >= Z_NEAR`.
    screen: Vec<[f64; 3]>,
    /// Attribute values, vertex-major, when the mesh has them and they were requested.
    attributes: Option<Vec<f64>>,
    /// The projection `u = fx·x/z + ox` into window coordinates (for near-plane clip points).
    fx: f64,
    fy: f64,
    ox: f64,
    oy: f64,
}

impl<'a> Prepared<'a> {
    fn new(m: &SceneMesh<'a>, k: &Intrinsics, roi: Roi, channels: usize, parallel: bool) -> Self {
        let r = m.pose.rotation.matrix();
        let t = m.pose.translation;
        let (ox, oy) = (k.cx - roi.x as f64, k.cy - roi.y as f64);
        let project = |v: &[f64; 3]| -> ([f64; 3], [f64; 3]) {
            let c = [
                r[(0, 0)] * v[0] + r[(0, 1)] * v[1] + r[(0, 2)] * v[2] + t[0],
                r[(1, 0)] * v[0] + r[(1, 1)] * v[1] + r[(1, 2)] * v[2] + t[1],
                r[(2, 0)] * v[0] + r[(2, 1)] * v[1] + r[(2, 2)] * v[2] + t[2],
            ];
            let s = if c[2] >= Z_NEAR {
                let q = 1.0 / c[2];
                [k.fx * c[0] * q + ox, k.fy * c[1] * q + oy, q]
            } else {
                [0.0; 3]
            };
            (c, s)
        };
        let (cam, screen): (Vec<_>, Vec<_>) = if parallel {
            m.vertices.par_iter().map(project).unzip()
        } else {
            m.vertices.iter().map(project).unzip()
        };
        Prepared {
            triangles: m.triangles,
            cam,
            screen,
            attributes: if channels > 0 {
                m.attributes.map(|a| a.to_f64())
            } else {
                None
            },
            fx: k.fx,
            fy: k.fy,
            ox,
            oy,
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
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Vec<Setup>> = const { std::cell::RefCell::new(Vec::new()) };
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

#[inline(always)]
fn setup_triangle(
    p: &Prepared<'_>,
    tri: &[u32; 3],
    (id, mesh): (u32, u32),
    roi: Roi,
    out: &mut Vec<Setup>,
) {
    let sc = [
        p.screen[tri[0] as usize],
        p.screen[tri[1] as usize],
        p.screen[tri[2] as usize],
    ];
    // q = 1/z > 0 marks a vertex in front of the near plane (see `Prepared::new`).
    let in_front = sc.map(|s| s[2] > 0.0);
    if in_front.iter().all(|&f| f) {
        // Cheap rejection of the many triangles that contain no pixel centre of the window (most
        // of them in a crop, or far away): pixel i is a candidate when min ≤ i + 0.5 ≤ max.
        let lo = |a: f64, b: f64| if a < b { a } else { b };
        let hi = |a: f64, b: f64| if a > b { a } else { b };
        let (min_x, max_x) = (
            lo(lo(sc[0][0], sc[1][0]), sc[2][0]),
            hi(hi(sc[0][0], sc[1][0]), sc[2][0]),
        );
        let (min_y, max_y) = (
            lo(lo(sc[0][1], sc[1][1]), sc[2][1]),
            hi(hi(sc[0][1], sc[1][1]), sc[2][1]),
        );
        let (w, h) = (roi.width as f64, roi.height as f64);
        if !(max_x > 0.5 && max_y > 0.5 && min_x < w - 0.5 && min_y < h - 0.5)
            || floor((max_x - 0.5).min(w)) < min_x - 0.5
            || floor((max_y - 0.5).min(h)) < min_y - 0.5
        {
            return;
        }
    }
    let corner = |v: u32| {
        let s = p.screen[v as usize];
        Corner {
            x: s[0],
            y: s[1],
            q: s[2],
            key: v as u64,
        }
    };
    if in_front.iter().all(|&f| f) {
        setup_piece(
            [corner(tri[0]), corner(tri[1]), corner(tri[2])],
            (id, mesh, false),
            roi,
            out,
        );
    } else if in_front.iter().any(|&f| f) {
        setup_clipped(p, tri, in_front, (id, mesh), roi, out);
    }
}

/// The rare triangle crossing the near plane, kept out of the hot loop.
#[cold]
#[inline(never)]
fn setup_clipped(
    p: &Prepared<'_>,
    tri: &[u32; 3],
    in_front: [bool; 3],
    (id, mesh): (u32, u32),
    roi: Roi,
    out: &mut Vec<Setup>,
) {
    let corner = |v: u32| {
        let s = p.screen[v as usize];
        Corner {
            x: s[0],
            y: s[1],
            q: s[2],
            key: v as u64,
        }
    };
    // Sutherland–Hodgman against z = Z_NEAR in camera space; the clip point of an edge is computed
    // from its lower-numbered vertex so that neighbours sharing the edge get the same point.
    let mut poly: Vec<Corner> = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (fa, fb) = (in_front[i], in_front[(i + 1) % 3]);
        if fa {
            poly.push(corner(a));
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
                x: p.fx * c[0] * q + p.ox,
                y: p.fy * c[1] * q + p.oy,
                q,
                key: (1u64 << 63) | (((lo as u64) << 31) ^ hi as u64),
            });
        }
    }
    for k in 1..poly.len().saturating_sub(1) {
        setup_piece([poly[0], poly[k], poly[k + 1]], (id, mesh, true), roi, out);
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
    out: &mut Vec<Setup>,
) {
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
        return;
    }
    let area = (c[1].x - c[0].x) * (c[2].y - c[0].y) - (c[1].y - c[0].y) * (c[2].x - c[0].x);
    if area == 0.0 || !area.is_finite() {
        return;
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
        let (lo, hi, s) = if q.key < p.key {
            (q, p, -sign)
        } else {
            (p, q, sign)
        };
        let a = -(hi.y - lo.y);
        let b = hi.x - lo.x;
        let cc = -(a * lo.x) - b * lo.y;
        let (a, b, cc) = (s * a, s * b, s * cc);
        *edge = Edge {
            a,
            // Only wide triangles use the span estimate; narrow ones test every column.
            inv_a: if x1 - x0 > NARROW { 1.0 / a } else { 0.0 },
            b,
            c: cc,
            owns_ties: a > 0.0 || (a == 0.0 && b > 0.0),
        };
    }
    let inv = 1.0 / area.abs();
    let qx = (edges[1].a * (c[1].q - c[0].q) + edges[2].a * (c[2].q - c[0].q)) * inv;
    let qy = (edges[1].b * (c[1].q - c[0].q) + edges[2].b * (c[2].q - c[0].q)) * inv;
    out.push(Setup {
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
    });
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
    stale: Option<[i32; 4]>,
    dirty: Option<[i32; 4]>,
    offsets: &'a [u32],
    prepared: &'a [Prepared<'a>],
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
    fn rasterize(&mut self, setups: &[Setup], w: usize) {
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        for &si in self.triangles {
            let s = &setups[si as usize];
            for y in s.y0.max(b0)..=s.y1.min(b1) {
                let py = y as f64 + 0.5;
                let Some((lo, hi)) = s.span(py) else { continue };
                let qrow = s.q0 + s.qy * py;
                let base = (y - b0) as usize * w;
                let depth = &mut self.depth[base + lo as usize..=base + hi as usize];
                let hit = &mut self.hit[base + lo as usize..=base + hi as usize];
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
            }
        }
    }

    /// Replace setup indices by triangle ids and compute depth, barycentrics and attributes.
    fn resolve(&mut self, setups: &[Setup], ctx: &Resolve<'_>, w: usize) {
        let k = ctx.camera;
        let nc = ctx.channels;
        // Only the rectangle the triangles touched can hold anything.
        let Some([x0, y0, x1, y1]) = ctx.dirty else {
            return;
        };
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        let pixels = (y0.max(b0)..=y1.min(b1))
            .flat_map(|y| (x0..=x1).map(move |x| (y - b0) as usize * w + x as usize));
        for i in pixels {
            let h = &mut self.hit[i];
            if *h == 0 {
                continue;
            }
            let s = &setups[*h as usize - 1];
            *h = s.id + 1;
            let p = &ctx.prepared[s.mesh as usize];
            let tri = p.triangles[(s.id - ctx.offsets[s.mesh as usize]) as usize];
            let (x, y) = (
                (i % w) as f64 + 0.5,
                (self.y0 as usize + i / w) as f64 + 0.5,
            );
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

impl Setup {
    /// The inclusive column range of this row (centre ordinate `py`) whose pixel centres pass all
    /// three edge tests, or `None`. Each edge test is monotone along the row (the rounded
    /// `a·x + row` is monotone in x), so the covered pixels form an interval; it is bracketed
    /// analytically and its ends confirmed with the exact per-pixel test, which therefore alone
    /// decides coverage.
    #[inline]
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
