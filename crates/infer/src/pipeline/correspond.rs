//! Stage 3: per crop pixel, visible → (μ, ν) → the 3D point on the patient's mesh with that
//! (μ, ν) (exact inversion of the per-vertex map, `crate::invert`), attached to the pixel
//! centre's frame position (docs/model_contract.md).

use nalgebra::{Point2, Point3};

use super::{Correspondences, Hint, Patient};
use crate::{BBox, Crop};

/// What the crop shows of the incus.
pub(super) struct Seen {
    /// Crop pixels above the visibility threshold (and inside the mask given).
    pub mask_pixels: usize,
    /// Tight frame box of those pixels (their squares in the crop).
    pub visible_bbox: Option<BBox>,
    pub correspondences: Correspondences,
}

/// The crop pixels inside the mask given with the frame, once: they restrict the
/// correspondences and the refinement, or (as the silhouette) replace the network's visibility.
pub(super) fn allowed_pixels(hint: &Hint<'_>, crop: &Crop, s: usize) -> Option<Vec<bool>> {
    hint.mask().map(|m| {
        (0..s * s)
            .map(|p| {
                let (x, y) = crop.pixel_to_frame((p % s) as f64, (p / s) as f64);
                m.contains(x, y)
            })
            .collect()
    })
}

/// The mask given as the visible incus: the network's visibility plane becomes it.
pub(super) fn impose_silhouette(output: &mut [f32], allowed: &[bool]) {
    for (v, &inside) in output[..allowed.len()].iter_mut().zip(allowed) {
        *v = if inside { 1.0 } else { 0.0 };
    }
}

/// The correspondences of the crop's visible pixels (`output`: the network's `[C, S, S]`).
pub(super) fn correspond(
    output: &[f32],
    crop: &Crop,
    threshold: f32,
    allowed: Option<&[bool]>,
    patient: &Patient,
) -> Seen {
    let s = crop.size;
    let plane = s * s;
    let mut c = Correspondences::default();
    let mut mask_pixels = 0;
    let (mut i_lo, mut i_hi, mut j_lo, mut j_hi) = (usize::MAX, 0, usize::MAX, 0);
    for j in 0..s {
        for i in 0..s {
            let p = j * s + i;
            if output[p] <= threshold {
                continue;
            }
            if allowed.is_some_and(|a| !a[p]) {
                continue;
            }
            let (x, y) = crop.pixel_to_frame(i as f64, j as f64);
            mask_pixels += 1;
            (i_lo, i_hi, j_lo, j_hi) = (i_lo.min(i), i_hi.max(i), j_lo.min(j), j_hi.max(j));
            let Some(hit) = patient
                .inverter
                .locate(output[plane + p] as f64, output[2 * plane + p] as f64)
            else {
                continue;
            };
            let q = hit.point(&patient.vertices);
            c.image.push(Point2::new(x, y));
            c.object.push(Point3::new(q[0], q[1], q[2]));
            c.pixel.push(p as u32);
        }
    }
    let visible_bbox = (mask_pixels > 0).then(|| {
        let step = crop.side / s as f64;
        BBox {
            x: crop.x0 + i_lo as f64 * step,
            y: crop.y0 + j_lo as f64 * step,
            w: (i_hi + 1 - i_lo) as f64 * step,
            h: (j_hi + 1 - j_lo) as f64 * step,
        }
    });
    Seen {
        mask_pixels,
        visible_bbox,
        correspondences: c,
    }
}
