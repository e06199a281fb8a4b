//! One window from start to end: buffer reuse and clearing of the last footprint, the choice
//! between the fused one-band path (small windows) and the banded one, the triangles binned
//! into bands of rows in scene order, and the bands run (in parallel when they are many).

use rayon::prelude::*;

use super::band::Band;
use super::candidates::is_candidate;
use super::dispatch::avx2_dispatch;
use super::fused::rasterize_fused;
use super::resolve::Resolve;
use super::scene::View;
use super::setup::{Setup, setup_triangle};
use super::{PosedScene, Render, RenderOptions, Roi};

/// Rows per parallel band. Triangles of the ossicles at 400 mm are ~12 px tall, so a band of 32
/// rows re-visits few triangles, and 1080 rows still give 34 bands to balance over the cores.
const BAND_ROWS: u32 = 32;

/// Windows smaller than this many pixels render on the calling thread, in the fused one-band path:
/// a 64×64 crop costs less than rayon's scheduling, and callers that render many crops
/// parallelise over crops instead.
pub(super) const PARALLEL_MIN_PIXELS: usize = 160 * 160;

thread_local! {
    pub(super) static SCRATCH: std::cell::RefCell<Vec<Setup>> = const { std::cell::RefCell::new(Vec::new()) };
    static CANDIDATES: std::cell::RefCell<Vec<u32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Rasterize and resolve the (valid) window `roi` of `scene` into `target`.
pub(super) fn rasterize_window(
    target: &mut Render,
    scene: &PosedScene<'_>,
    roi: Roi,
    options: RenderOptions,
) {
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
