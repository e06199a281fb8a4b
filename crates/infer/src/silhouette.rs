//! The predicted silhouette as a signed distance field, and the contour term of the refinement.
//!
//! The (μ, ν) residuals of the refinement (`crate::refine`) leave the patch's distance to the
//! camera weakly determined: on a nearly orthographic view a flattened (μ, ν) map — what the network
//! predicts on an unseen patient — is explained as well by a patch moved towards the camera as by
//! the true one (docs/experiments/2026-12-13-contour-term.md: depth errors of 50–90 %). The outline of the visible incus fixes
//! position, in-plane rotation and scale. Its term pulls every contour pixel of the rendered mapped
//! region onto the predicted silhouette's boundary, as in region/contour-based tracking (e.g.
//! Prisacariu & Reid, "PWP3D", IJCV 2012, who differentiate through the contour points' 3D
//! positions the same way):
//!
//! `r_k = D(π(R X_k + t)) + ½`, k over the rendered contour pixels (whose centres lie half a pixel
//! inside the rendered outline),
//!
//! with `X_k` the object point seen at contour pixel k (held fixed on the object during a step,
//! re-extracted after each accepted step) and `D` the signed distance (crop pixels, bilinear) to
//! the predicted mask's boundary (the amodal silhouette's, when the network gives one and
//! `ScoreOptions::amodal`): positive outside the mask, negative inside. A contour point inside
//! the mask is pushed outwards, one outside pulled in, so the term grows a too-small rendered patch
//! and shrinks a too-large one. Its loss is the same bounded Geman–McClure as the (μ, ν) term, so
//! boundary stretches the network missed (or tissue that hides part of the incus in the image but
//! not in the render) stop pulling.

use crate::distance::nearest_feature;

/// Signed distance (crop pixels) to the boundary of a mask on an S × S grid: `> 0` outside,
/// `< 0` inside, 0 half-way between an inside and an outside pixel centre.
#[derive(Debug, Clone)]
pub(crate) struct SignedDistance {
    size: usize,
    d: Vec<f64>,
}

impl SignedDistance {
    /// `None` when the mask is empty or full (no boundary).
    pub(crate) fn new(mask: &[bool], size: usize) -> Option<SignedDistance> {
        let inside = nearest_feature(mask, size, size)?;
        let outside_mask: Vec<bool> = mask.iter().map(|&m| !m).collect();
        let outside = nearest_feature(&outside_mask, size, size)?;
        let dist = |p: usize, q: u32| {
            let q = q as usize;
            let dx = (p % size) as f64 - (q % size) as f64;
            let dy = (p / size) as f64 - (q / size) as f64;
            (dx * dx + dy * dy).sqrt()
        };
        let d = (0..size * size)
            .map(|p| {
                if mask[p] {
                    -(dist(p, outside[p]) - 0.5)
                } else {
                    dist(p, inside[p]) - 0.5
                }
            })
            .collect();
        Some(SignedDistance { size, d })
    }

    /// The distance and its gradient at continuous crop coordinates (pixel i's centre at i + ½),
    /// bilinear between pixel centres; beyond the outermost centres the border value continues
    /// with the border cell's gradient (a contour point leaving the crop keeps being pulled back).
    pub(crate) fn sample(&self, x: f64, y: f64) -> (f64, [f64; 2]) {
        let n = self.size;
        if n < 2 {
            return (self.d[0], [0.0, 0.0]);
        }
        let (u, v) = (x - 0.5, y - 0.5);
        let i0 = u.floor().clamp(0.0, (n - 2) as f64);
        let j0 = v.floor().clamp(0.0, (n - 2) as f64);
        let (fx, fy) = (u - i0, v - j0);
        let (i, j) = (i0 as usize, j0 as usize);
        let at = |a: usize, b: usize| self.d[b * n + a];
        let (d00, d10, d01, d11) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
        let value = d00 * (1.0 - fx) * (1.0 - fy)
            + d10 * fx * (1.0 - fy)
            + d01 * (1.0 - fx) * fy
            + d11 * fx * fy;
        let gx = (d10 - d00) * (1.0 - fy) + (d11 - d01) * fy;
        let gy = (d01 - d00) * (1.0 - fx) + (d11 - d10) * fx;
        (value, [gx, gy])
    }
}

/// The contour pixels of a rendered region on an S × S crop: region pixels with a 4-neighbour
/// outside it. Pixels on the crop's border are left out: there the region may go on beyond the
/// crop, where the network saw nothing.
pub(crate) fn contour_pixels(region: &[bool], size: usize) -> Vec<usize> {
    let mut out = Vec::new();
    if size < 3 {
        return out;
    }
    for j in 1..size - 1 {
        for i in 1..size - 1 {
            let p = j * size + i;
            if region[p]
                && !(region[p - 1] && region[p + 1] && region[p - size] && region[p + size])
            {
                out.push(p);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(size: usize, cx: f64, cy: f64, r: f64) -> Vec<bool> {
        (0..size * size)
            .map(|p| {
                let (x, y) = ((p % size) as f64 + 0.5, (p / size) as f64 + 0.5);
                (x - cx).hypot(y - cy) <= r
            })
            .collect()
    }

    #[test]
    fn the_signed_distance_of_a_disc_is_its_radial_distance() {
        let (n, c, r) = (64, 30.3, 12.0);
        let sd = SignedDistance::new(&disc(n, c, c, r), n).unwrap();
        // Along a ray from the centre the field grows by one per pixel and crosses zero near r.
        for &(x, y) in &[
            (c + 20.0, c),
            (c, c - 17.0),
            (c + 8.0, c + 8.0),
            (c + 3.0, c),
        ] {
            let (d, g) = sd.sample(x, y);
            let radial = (x - c).hypot(y - c) - r;
            assert!((d - radial).abs() < 0.8, "at ({x}, {y}): {d} vs {radial}");
            // The gradient points away from the centre.
            let dot = g[0] * (x - c) + g[1] * (y - c);
            assert!(dot > 0.0, "gradient {g:?} at ({x}, {y})");
        }
        assert!(SignedDistance::new(&vec![false; n * n], n).is_none());
        assert!(SignedDistance::new(&vec![true; n * n], n).is_none());
    }

    #[test]
    fn contour_pixels_are_the_region_boundary_inside_the_crop() {
        let n = 16;
        let mut region = vec![false; n * n];
        // A 5 × 4 block and a strip along the crop's left edge.
        for j in 3..7 {
            for i in 4..9 {
                region[j * n + i] = true;
            }
        }
        for j in 0..n {
            region[j * n] = true;
        }
        let c = contour_pixels(&region, n);
        // The block's outline: 2·5 + 2·2 pixels; the strip lies on the border and is left out.
        assert_eq!(c.len(), 14);
        assert!(c.iter().all(|&p| p % n != 0));
        assert!(!c.contains(&(4 * n + 6)), "an interior pixel");
    }
}
