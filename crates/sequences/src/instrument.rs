//! A synthetic surgical instrument: a grey metallic shaft with a rounded tip, shaded as a
//! cylinder lit from the microscope (diffuse falloff towards its silhouette and a specular
//! highlight along its length), drawn anti-aliased over a frame.

use nalgebra::{Point2, Vector2};

use crate::appearance::Canvas;

/// Where the shaft is in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaft {
    /// The rounded end, px.
    pub tip: Point2<f64>,
    /// Unit vector from the tip towards the handle (which lies outside the image).
    pub axis: Vector2<f64>,
    /// Diameter, px.
    pub width_px: f64,
}

const METAL: [f32; 3] = [148.0, 152.0, 158.0];
/// Where the highlight runs across the shaft (−1 … 1 from one side to the other).
const HIGHLIGHT_AT: f64 = -0.35;
const HIGHLIGHT_WIDTH: f64 = 0.16;
/// Weight of the highlight at its centre, and its level.
const HIGHLIGHT_PEAK: f64 = 0.85;
const HIGHLIGHT_LEVEL: f32 = 250.0;

impl Shaft {
    /// Draw the shaft; returns the pixels it covers by at least half.
    pub fn draw(&self, canvas: &mut Canvas) -> Vec<bool> {
        let (w, h) = (canvas.width as usize, canvas.height as usize);
        let mut covered = vec![false; w * h];
        let r = self.width_px / 2.0;
        let far = self.tip + self.axis * 4.0 * (w + h) as f64;
        let (x0, x1) = (
            self.tip.x.min(far.x) - r - 1.0,
            self.tip.x.max(far.x) + r + 1.0,
        );
        let (y0, y1) = (
            self.tip.y.min(far.y) - r - 1.0,
            self.tip.y.max(far.y) + r + 1.0,
        );
        let xs = (x0.max(0.0) as usize)..(x1.min(w as f64).max(0.0) as usize);
        let ys = (y0.max(0.0) as usize)..(y1.min(h as f64).max(0.0) as usize);
        let normal = Vector2::new(-self.axis.y, self.axis.x);
        for y in ys {
            for x in xs.clone() {
                let p = Point2::new(x as f64 + 0.5, y as f64 + 0.5);
                let d = p - self.tip;
                let along = d.dot(&self.axis);
                // Beyond the tip the shaft ends in a hemisphere: the offset is radial there.
                let (dist, side) = if along >= 0.0 {
                    let s = d.dot(&normal);
                    (s.abs(), s)
                } else {
                    let n = d.norm();
                    (
                        n,
                        if n > 0.0 {
                            n * d.dot(&normal).signum()
                        } else {
                            0.0
                        },
                    )
                };
                let alpha = (r - dist + 0.5).clamp(0.0, 1.0) as f32;
                if alpha <= 0.0 {
                    continue;
                }
                let s = (side / r).clamp(-1.0, 1.0);
                let nz = (1.0 - s * s).max(0.0).sqrt();
                let diffuse = (0.25 + 0.75 * nz) as f32;
                // The highlight blends the metal towards near-white (rather than adding to
                // it), so that the shaft never saturates past white.
                let spec = (HIGHLIGHT_PEAK
                    * (-((s - HIGHLIGHT_AT) / HIGHLIGHT_WIDTH).powi(2)).exp())
                    as f32;
                let i = 3 * (y * w + x);
                for (c, &metal) in METAL.iter().enumerate() {
                    let v = metal * diffuse * (1.0 - spec) + HIGHLIGHT_LEVEL * spec;
                    canvas.data[i + c] = canvas.data[i + c] * (1.0 - alpha) + v * alpha;
                }
                if alpha >= 0.5 {
                    covered[y * w + x] = true;
                }
            }
        }
        covered
    }
}

/// The shaft of frame `k` of a sweep of `frames` frames across a target centred at `centre`
/// with radius `radius_px`: the shaft moves sideways (perpendicular to its axis) from clear of
/// the target on one side to clear of it on the other, its tip past the centre so that the
/// middle frames cover the target.
pub fn sweep(
    centre: Point2<f64>,
    radius_px: f64,
    axis_angle_rad: f64,
    width_px: f64,
    k: usize,
    frames: usize,
) -> Shaft {
    let axis = Vector2::new(axis_angle_rad.cos(), axis_angle_rad.sin());
    let normal = Vector2::new(-axis.y, axis.x);
    let reach = radius_px + width_px;
    let s = if frames > 1 {
        k as f64 / (frames - 1) as f64
    } else {
        0.5
    };
    let lateral = (2.0 * s - 1.0) * (reach + width_px / 2.0);
    Shaft {
        tip: centre - axis * reach + normal * lateral,
        axis,
        width_px,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_middle_of_a_sweep_covers_the_centre_and_its_ends_do_not() {
        let centre = Point2::new(100.0, 80.0);
        let mut hits = Vec::new();
        for k in 0..15 {
            let mut c = Canvas {
                width: 200,
                height: 160,
                data: vec![0.0; 200 * 160 * 3],
            };
            let covered = sweep(centre, 20.0, 0.7, 16.0, k, 15).draw(&mut c);
            hits.push(covered[80 * 200 + 100]);
            // A shaded metal: brightest at the highlight, never above white.
            assert!(c.data.iter().all(|&v| v <= 255.0 + 1e-3));
        }
        assert!(hits[7], "middle frame");
        assert!(!hits[0] && !hits[14], "ends: {hits:?}");
    }
}
