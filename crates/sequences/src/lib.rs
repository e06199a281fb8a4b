//! Test video sequences with exact truth, for the tracker's tests and benchmarks:
//!
//! - [`review`]: exact re-views of a real frame (a shared case): a smooth camera roll and pan
//!   warp the frame by K R K⁻¹ (`incusreg_eval::reviews`), so the truth moves by R exactly;
//!   exposure changes, defocus, sensor noise, a synthetic instrument sweeping over the incus for
//!   10–20 frames ([`instrument`]) and one cut (a jump of 60°), on a fixed [`timeline`];
//! - [`rendered`]: the built-in phantom or a case's meshes under object motion (out-of-plane
//!   rotation, roll, depth changes), rendered by `incusreg_render` over procedural tissue;
//! - [`output`]: a folder of PNGs and / or an H.264 MP4 (`incusreg_video`), with `truth.json`
//!   ([`truth`]) beside them.
//!
//! Every sequence is deterministic for its seed and generated one frame at a time.
//! `cargo run --release -p incusreg-sequences --example make_sequence -- --help` writes one.

pub mod appearance;
mod error;
pub mod instrument;
pub mod output;
pub mod rendered;
pub mod review;
pub mod texture;
pub mod timeline;
pub mod truth;

pub use error::SequenceError;
pub use output::{Format, Header, write_sequence};
pub use rendered::{RenderedOptions, RenderedSequence, Scene, rendered_sequence};
pub use review::{ReviewOptions, ReviewSequence, review_sequence};
pub use truth::{Flags, FrameTruth, SequenceTruth};

use appearance::Canvas;
use incusreg_pnp::Intrinsics;
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// The random stream of frame `i` (noise): independent of how many frames came before.
pub(crate) fn frame_rng(seed: u64, i: usize) -> Pcg64 {
    Pcg64::seed_from_u64(seed ^ (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

pub(crate) fn check_common(
    frames: usize,
    fps: u32,
    downscale: u32,
    camera: &Intrinsics,
) -> Result<(), SequenceError> {
    if frames == 0 || fps == 0 {
        return Err(SequenceError::Invalid(
            "a sequence needs at least one frame and a frame rate of at least 1".into(),
        ));
    }
    if downscale == 0
        || !camera.width.is_multiple_of(downscale)
        || !camera.height.is_multiple_of(downscale)
    {
        return Err(SequenceError::Invalid(format!(
            "the downscale {downscale} must divide the frame size {}×{}",
            camera.width, camera.height
        )));
    }
    Ok(())
}

/// Box-filter the canvas down by an integer factor: output pixel (i, j) is the mean of input
/// pixels [d i, d i + d) × [d j, d j + d), so continuous coordinates scale by exactly 1/d and
/// K becomes diag(1/d, 1/d, 1) K.
pub(crate) fn downscale(c: &Canvas, d: u32) -> Canvas {
    if d == 1 {
        return c.clone();
    }
    let (w, h) = ((c.width / d) as usize, (c.height / d) as usize);
    let (d, src_w) = (d as usize, c.width as usize);
    let mut out = vec![0f32; 3 * w * h];
    let norm = 1.0 / (d * d) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0f32; 3];
            for yy in y * d..y * d + d {
                for xx in x * d..x * d + d {
                    let i = 3 * (yy * src_w + xx);
                    for (k, a) in acc.iter_mut().enumerate() {
                        *a += c.data[i + k];
                    }
                }
            }
            for k in 0..3 {
                out[3 * (y * w + x) + k] = acc[k] * norm;
            }
        }
    }
    Canvas {
        width: w as u32,
        height: h as u32,
        data: out,
    }
}

/// Tight box `[x, y, w, h]` and pixel count of a full-resolution mask seen at 1/`d` (an output
/// pixel is in when at least half of its d × d block is).
pub(crate) fn mask_stats(
    mask: &[bool],
    width: u32,
    height: u32,
    d: u32,
) -> (Option<[u32; 4]>, usize) {
    let (w, h, d) = (width / d, height / d, d as usize);
    let (mut x0, mut y0, mut x1, mut y1, mut n) = (u32::MAX, u32::MAX, 0, 0, 0);
    for y in 0..h {
        for x in 0..w {
            let inside = (0..d)
                .flat_map(|j| (0..d).map(move |i| (i, j)))
                .filter(|&(i, j)| mask[(y as usize * d + j) * width as usize + x as usize * d + i])
                .count();
            if 2 * inside >= d * d {
                n += 1;
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
    }
    ((n > 0).then(|| [x0, y0, x1 - x0 + 1, y1 - y0 + 1]), n)
}
