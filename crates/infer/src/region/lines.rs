//! Correspondence lines and the discrete posterior of the contour's location along each (SRT3D,
//! Stoiber et al., IJCV 2022; first in Stoiber et al., "A sparse Gaussian approach to
//! region-based 6DoF object tracking", ACCV 2020).
//!
//! A correspondence line starts at a contour point c with the outward normal n. Its pixels are
//! taken one step at a time along the normal's dominant image axis (the other coordinate rounded),
//! so a step advances `1/n̄` px along n, `n̄ = max(|n_x|, |n_y|)`; s consecutive pixels form a
//! segment (the scale s of the coarse-to-fine schedule). A segment's colours give the probability
//! that it is foreground or background, the product of its pixels' posteriors
//! (`histogram::ColourHistograms`), normalised. The line's midpoint lies `Δr` px from c along n
//! (the pixel grid's offset).
//!
//! With SRT3D's smoothed step functions `h_f(x) = ½ − α_h tanh(x / 2s_h)`, `h_b = 1 − h_f` (α_h
//! the amplitude, s_h the slope; s_h = 0 is the step `½ − α_h sign x`, the authors' default,
//! with α_h = 0.36), the posterior of the contour lying at segment position d is
//!
//! `p(d | ω, l) ∝ ∏_{x ∈ ω} Σ_{i ∈ {f,b}} h_i(x − d) p_i(y(x))`,
//!
//! the product over the F segments of the line around d (F = 8, the function length), evaluated
//! at the D = 12 positions d ∈ {−(D−1)/2, …, (D−1)/2} (the distribution length; a line holds
//! F + D − 1 segments). Its mean μ and variance σ² (floored at SRT3D's minimum for a step
//! function of amplitude α_h, `1 / (2 atanh(2α_h)²)`, the variance a perfect segmentation gives)
//! are what the Newton step uses (`newton`).

use image::RgbImage;
use nalgebra::Vector3;

use super::contour::ContourPoint;
use super::histogram::ColourHistograms;

/// The lookup of `h_f` at the F segment centres around a contour position.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StepFunction {
    foreground: Vec<f64>,
    /// The distinct values of `foreground` and, per segment, which one it is: a step (s_h = 0)
    /// has two, `½ ± α_h`, so a line's D·F mixture logarithms are 2(F + D − 1) distinct ones.
    levels: Vec<f64>,
    level: Vec<usize>,
    min_variance: f64,
}

impl StepFunction {
    pub(crate) fn new(length: usize, amplitude: f64, slope: f64) -> StepFunction {
        let foreground: Vec<f64> = (0..length)
            .map(|j| {
                let x = j as f64 - (length as f64 - 1.0) / 2.0;
                if slope > 0.0 {
                    0.5 - amplitude * (x / (2.0 * slope)).tanh()
                } else {
                    0.5 - amplitude * x.signum()
                }
            })
            .collect();
        // SRT3D (its analysis of the step functions): the variance of the posterior of a perfectly segmented line is that of a
        // Laplace distribution for the step (1/(2 atanh(2α)²)), of a Gaussian of variance s_h
        // for a smoothed step; the larger one is a floor on every line's variance.
        let laplace = 1.0 / (2.0 * (2.0 * amplitude).atanh().powi(2));
        let mut levels: Vec<f64> = Vec::new();
        let level = foreground
            .iter()
            .map(|h| match levels.iter().position(|l| l == h) {
                Some(i) => i,
                None => {
                    levels.push(*h);
                    levels.len() - 1
                }
            })
            .collect();
        StepFunction {
            foreground,
            levels,
            level,
            min_variance: laplace.max(slope),
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.foreground.len()
    }
}

/// One correspondence line with its contour posterior.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Line {
    /// The contour point's mesh point (object frame) and its pixel, normal and extents.
    pub point: ContourPoint,
    /// Signed distance (px along the normal) of the line's midpoint from the contour pixel.
    pub delta_r: f64,
    /// Segments per pixel along the normal: `n̄ / s`.
    pub to_segments: f64,
    /// ln p(d) at the D positions (normalised).
    pub log_distribution: Vec<f64>,
    /// μ and σ² of the posterior (segments, from the midpoint).
    pub mean: f64,
    pub variance: f64,
}

impl Line {
    /// The offset (px along the normal) of the contour itself beyond the contour pixel's centre:
    /// the silhouette's edge lies between that centre and the next rendered pixel outwards, on
    /// average half a step, `n̄ p/2` px for rendered pixels of p frame pixels.
    pub(crate) fn edge_offset(&self) -> f64 {
        self.point.edge_offset()
    }

    /// The contour position (segments from the line's midpoint) that the image point `u` on the
    /// contour predicts: `d = (nᵀ(u − c) + n̄/2 − Δr) n̄/s`.
    pub(crate) fn position(&self, u: [f64; 2]) -> f64 {
        let p = &self.point;
        let along = p.normal[0] * (u[0] - p.centre[0]) + p.normal[1] * (u[1] - p.centre[1]);
        (along + self.edge_offset() - self.delta_r) * self.to_segments
    }

    /// `∂ ln p/∂d` at position d from the neighbouring values of the discrete posterior (SRT3D
    /// local optimisation: the finite difference scaled by the learning rate and the
    /// variance); `None` when d lies outside the distribution.
    pub(crate) fn local_slope(&self, d: f64, rate: f64) -> Option<f64> {
        let n = self.log_distribution.len();
        let index = d + (n as f64 - 1.0) / 2.0;
        if index.is_nan() || index < 0.0 {
            return None;
        }
        let lower = index.floor() as usize;
        let upper = lower + 1;
        if upper >= n {
            return None;
        }
        Some((self.log_distribution[upper] - self.log_distribution[lower]) * rate / self.variance)
    }

    pub(crate) fn object(&self) -> &Vector3<f64> {
        &self.point.object
    }
}

/// The correspondence line of `point` in `frame` at `scale` pixels a segment with
/// `distribution_length` positions, or `None` when it leaves the image or the object's extent
/// along it is below `min_segments` segments on either side (SRT3D's minimum continuous
/// distance: a thin part or a gap would hold two contours in one line).
pub(crate) fn correspondence_line(
    frame: &RgbImage,
    histograms: &ColourHistograms,
    point: &ContourPoint,
    scale: usize,
    step: &StepFunction,
    distribution_length: usize,
    min_segments: f64,
) -> Option<Line> {
    let s = scale.max(1);
    if point.inside_px.min(point.outside_px) < min_segments * s as f64 {
        return None;
    }
    let segments = step.len() + distribution_length - 1;
    let pixels = segments * s;
    let n = point.normal;
    let major = usize::from(n[1].abs() > n[0].abs());
    let minor = 1 - major;
    let nm = n[major];
    let sgn = nm.signum();
    let c = point.centre;
    let half = (pixels as f64 - 1.0) / 2.0;
    let a_start = (c[major] - sgn * half).floor() + 0.5;
    let delta_r = (a_start + sgn * half - c[major]) / nm;
    let (w, h) = (frame.width() as i64, frame.height() as i64);
    let mut seg_f = vec![1.0f64; segments];
    let mut seg_b = vec![1.0f64; segments];
    for k in 0..pixels {
        let a = a_start + sgn * k as f64;
        let rho = (a - c[major]) / nm;
        let m = c[minor] + rho * n[minor];
        let (px, py) = if major == 0 {
            (a.floor() as i64, m.floor() as i64)
        } else {
            (m.floor() as i64, a.floor() as i64)
        };
        if px < 0 || py < 0 || px >= w || py >= h {
            return None;
        }
        let pf = histograms.foreground_posterior(frame.get_pixel(px as u32, py as u32).0);
        seg_f[k / s] *= pf;
        seg_b[k / s] *= 1.0 - pf;
    }
    for (f, b) in seg_f.iter_mut().zip(seg_b.iter_mut()) {
        let sum = *f + *b;
        if sum > 0.0 {
            *f /= sum;
            *b /= sum;
        } else {
            (*f, *b) = (0.5, 0.5);
        }
    }
    let mut log_p = log_distribution(step, &seg_f, &seg_b, distribution_length, false);
    let top = log_p.iter().copied().fold(f64::MIN, f64::max);
    let total: f64 = log_p.iter().map(|l| (l - top).exp()).sum();
    let log_total = top + total.ln();
    for l in &mut log_p {
        *l -= log_total;
    }
    let (mut mean, mut var) = (0.0, 0.0);
    for (i, l) in log_p.iter().enumerate() {
        mean += i as f64 * l.exp();
    }
    for (i, l) in log_p.iter().enumerate() {
        var += (i as f64 - mean).powi(2) * l.exp();
    }
    Some(Line {
        point: *point,
        delta_r,
        to_segments: nm.abs() / s as f64,
        log_distribution: log_p,
        mean: mean - (distribution_length as f64 - 1.0) / 2.0,
        variance: var.max(step.min_variance),
    })
}

/// `ln p(d)` before normalisation at the D positions: `Σ_j ln(h_f(j) p_f(d + j) + h_b(j) p_b(d +
/// j))`. Each distinct value of `h_f` takes the logarithm of every segment's mixture once, unless
/// that is more work than the D·F terms (a smoothed step) or `direct`; the terms and their order
/// of summation are the same either way, so is the result.
fn log_distribution(
    step: &StepFunction,
    seg_f: &[f64],
    seg_b: &[f64],
    distribution_length: usize,
    direct: bool,
) -> Vec<f64> {
    let hf = &step.foreground;
    let segments = seg_f.len();
    if direct || step.levels.len() * segments >= hf.len() * distribution_length {
        return (0..distribution_length)
            .map(|d| {
                (0..hf.len())
                    .map(|j| (hf[j] * seg_f[d + j] + (1.0 - hf[j]) * seg_b[d + j]).ln())
                    .sum::<f64>()
            })
            .collect();
    }
    let table: Vec<Vec<f64>> = step
        .levels
        .iter()
        .map(|&h| {
            (0..segments)
                .map(|i| (h * seg_f[i] + (1.0 - h) * seg_b[i]).ln())
                .collect()
        })
        .collect();
    (0..distribution_length)
        .map(|d| {
            (0..hf.len())
                .map(|j| table[step.level[j]][d + j])
                .sum::<f64>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The logarithms taken once per level give the direct sum to the last bit, for the step
    /// (two levels) and a smoothed step (F levels: computed directly).
    #[test]
    fn the_shared_logarithms_give_the_direct_sum_exactly() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % 10_000) as f64 / 10_000.0
        };
        for slope in [0.0, 0.5] {
            let step = StepFunction::new(8, 0.36, slope);
            assert_eq!(step.levels.len(), if slope == 0.0 { 2 } else { 8 });
            let seg_f: Vec<f64> = (0..19).map(|_| next()).collect();
            let seg_b: Vec<f64> = seg_f.iter().map(|f| 1.0 - f).collect();
            let shared = log_distribution(&step, &seg_f, &seg_b, 12, false);
            let direct = log_distribution(&step, &seg_f, &seg_b, 12, true);
            assert_eq!(shared, direct, "slope {slope}");
        }
    }

    /// A vertical edge at x = 40.3 between a foreground and a background colour: the posterior's
    /// mean along a rightward line from a contour pixel at x = 38.5 lies at the edge.
    #[test]
    fn the_posterior_peaks_at_the_image_edge() {
        let edge = 40.0;
        let mut frame = RgbImage::from_pixel(120, 60, image::Rgb([40, 160, 40]));
        for y in 0..60 {
            for x in 0..edge as u32 {
                frame.put_pixel(x, y, image::Rgb([220, 200, 170]));
            }
        }
        let mut hist = ColourHistograms::new(32).unwrap();
        let learn_at = ContourPoint {
            object: Vector3::zeros(),
            centre: [edge - 0.5, 30.5],
            normal: [1.0, 0.0],
            normal_object: Vector3::zeros(),
            inside_px: 30.0,
            outside_px: 60.0,
            pixel_px: 1.0,
        };
        assert!(hist.learn(&frame, &[learn_at], 1.0, 18.0, 0.2, 0.2));
        let step = StepFunction::new(8, 0.36, 0.0);
        for (cx, s) in [(36.5, 1), (38.5, 1), (41.5, 1), (35.5, 2)] {
            let for_line = ContourPoint {
                centre: [cx, 30.5],
                ..learn_at
            };
            let line = correspondence_line(&frame, &hist, &for_line, s, &step, 12, 0.0).unwrap();
            // The contour's pixel-space position from the posterior mean: the edge.
            let at = line.point.centre[0] + line.delta_r + line.mean / line.to_segments;
            assert!(
                (at - edge).abs() < 0.51 * s as f64,
                "c {cx}, s {s}: {at} vs {edge}"
            );
            assert!(line.variance >= step.min_variance);
            assert!(
                (line.log_distribution.iter().map(|l| l.exp()).sum::<f64>() - 1.0).abs() < 1e-9
            );
        }
    }
}
