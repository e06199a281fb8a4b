//! Foreground / background colour histograms and the pixel-wise segmentation posterior
//! (SRT3D, Stoiber et al., IJCV 2022, its region-based probabilistic model, after Bibby & Reid
//! 2008 and RBOT, Tjaden et al. 2018).
//!
//! The colour model of the object (f) and of its surroundings (b) are two normalised histograms
//! over quantised RGB, `p(y | m_i)`, i ∈ {f, b}. With equal priors the pixel-wise posterior of a
//! colour y is
//!
//! `p_i(y) = p(y | m_i) / (p(y | m_f) + p(y | m_b))`,
//!
//! ½ each for a colour neither histogram has seen. The histograms are learnt from the pixels
//! along the correspondence lines at a known pose (the foreground ones inside the projected
//! contour, the background ones outside) and then blended into the running ones with a learning
//! rate α_i each frame: `p_t(y | m_i) = α_i p̂(y | m_i) + (1 − α_i) p_{t−1}(y | m_i)` (SRT3D
//! α_f = α_b = 0.2 in the authors' released settings).

use image::RgbImage;

use super::contour::ContourPoint;

/// The running colour histograms of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct ColourHistograms {
    /// log₂ of the bins per channel.
    bits: u32,
    foreground: Vec<f32>,
    background: Vec<f32>,
    /// Whether a first frame has been learnt (the first learning replaces, later ones blend).
    learnt: bool,
}

impl ColourHistograms {
    /// Empty histograms with `bins` bins per channel (a power of two from 2 to 64; SRT3D uses 32,
    /// i.e. 32³ bins). `None` for another count.
    pub fn new(bins: u32) -> Option<ColourHistograms> {
        if !(2..=64).contains(&bins) || !bins.is_power_of_two() {
            return None;
        }
        let bits = bins.trailing_zeros();
        let n = 1usize << (3 * bits);
        Some(ColourHistograms {
            bits,
            foreground: vec![0.0; n],
            background: vec![0.0; n],
            learnt: false,
        })
    }

    /// Bins per channel.
    pub fn bins(&self) -> u32 {
        1 << self.bits
    }

    /// Whether a frame has been learnt.
    pub fn is_learnt(&self) -> bool {
        self.learnt
    }

    #[inline]
    fn bin(&self, rgb: [u8; 3]) -> usize {
        let shift = 8 - self.bits;
        let b = self.bits;
        ((rgb[0] as usize >> shift) << (2 * b))
            | ((rgb[1] as usize >> shift) << b)
            | (rgb[2] as usize >> shift)
    }

    /// `p_f(y)`, the posterior that a pixel of colour `rgb` shows the object (½ for a colour
    /// neither histogram has seen).
    #[inline]
    pub fn foreground_posterior(&self, rgb: [u8; 3]) -> f64 {
        let i = self.bin(rgb);
        let (f, b) = (self.foreground[i] as f64, self.background[i] as f64);
        if f + b > 0.0 { f / (f + b) } else { 0.5 }
    }

    /// Learn from the pixels along the contour points' normals in `frame`: foreground from
    /// `skip_px` inside the contour up to `length_px` further in (but not past half the object's
    /// extent along the line), background likewise outside. The first call replaces the
    /// histograms; later ones blend with the learning rates. Returns false (nothing changed) when
    /// either side had no pixel.
    pub(crate) fn learn(
        &mut self,
        frame: &RgbImage,
        points: &[ContourPoint],
        skip_px: f64,
        length_px: f64,
        rate_foreground: f64,
        rate_background: f64,
    ) -> bool {
        let n = self.foreground.len();
        let mut f = vec![0f32; n];
        let mut b = vec![0f32; n];
        let (w, h) = (frame.width() as i64, frame.height() as i64);
        let add = |hist: &mut Vec<f32>, x: f64, y: f64| -> bool {
            let (i, j) = (x.floor() as i64, y.floor() as i64);
            if i < 0 || j < 0 || i >= w || j >= h {
                return false;
            }
            let p = frame.get_pixel(i as u32, j as u32).0;
            hist[self.bin(p)] += 1.0;
            true
        };
        let (mut nf, mut nb) = (0usize, 0usize);
        for p in points {
            // The samples keep their distances from the silhouette's edge whatever the
            // resolution the point was found at: from a coarser render the edge lies
            // `(p − 1) n̄/2` px farther out than from the frame's own pixels.
            let shift = p.edge_offset() - 0.5 * p.normal[0].abs().max(p.normal[1].abs());
            let c = [
                p.centre[0] + p.normal[0] * shift,
                p.centre[1] + p.normal[1] * shift,
            ];
            // Half of the extent on each side: the other half belongs to the contour on the
            // opposite side of a thin part.
            let steps_f = (p.inside_px - 2.0 * skip_px)
                .min(length_px)
                .max(0.0)
                .round() as usize;
            let steps_b = (p.outside_px - 2.0 * skip_px)
                .min(length_px)
                .max(0.0)
                .round() as usize;
            for s in 0..steps_f {
                let r = skip_px + s as f64;
                if !add(&mut f, c[0] - p.normal[0] * r, c[1] - p.normal[1] * r) {
                    break;
                }
                nf += 1;
            }
            for s in 0..steps_b {
                let r = skip_px + s as f64;
                if !add(&mut b, c[0] + p.normal[0] * r, c[1] + p.normal[1] * r) {
                    break;
                }
                nb += 1;
            }
        }
        if nf == 0 || nb == 0 {
            return false;
        }
        let (af, ab) = if self.learnt {
            (rate_foreground, rate_background)
        } else {
            (1.0, 1.0)
        };
        blend(&mut self.foreground, &f, nf as f64, af);
        blend(&mut self.background, &b, nb as f64, ab);
        self.learnt = true;
        true
    }
}

/// `h ← α ĥ/Σĥ + (1 − α) h`.
fn blend(h: &mut [f32], counts: &[f32], total: f64, rate: f64) {
    let a = (rate / total) as f32;
    let keep = (1.0 - rate) as f32;
    for (x, &c) in h.iter_mut().zip(counts) {
        *x = keep * *x + a * c;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_posterior_of_a_learnt_colour_favours_its_side() {
        // A frame whose left half is red and right half green, the contour at x = 50 with the
        // normal pointing right (outwards): red is foreground.
        let mut frame = RgbImage::from_pixel(100, 40, image::Rgb([200, 30, 30]));
        for y in 0..40 {
            for x in 50..100 {
                frame.put_pixel(x, y, image::Rgb([30, 200, 30]));
            }
        }
        let points: Vec<ContourPoint> = (5..35)
            .map(|y| ContourPoint {
                object: nalgebra::Vector3::zeros(),
                centre: [49.5, y as f64 + 0.5],
                normal: [1.0, 0.0],
                normal_object: nalgebra::Vector3::zeros(),
                inside_px: 40.0,
                outside_px: 40.0,
                pixel_px: 1.0,
            })
            .collect();
        let mut h = ColourHistograms::new(32).unwrap();
        assert!(h.learn(&frame, &points, 1.0, 18.0, 0.2, 0.2));
        assert!(h.foreground_posterior([200, 30, 30]) > 0.99);
        assert!(h.foreground_posterior([30, 200, 30]) < 0.01);
        assert_eq!(h.foreground_posterior([0, 0, 255]), 0.5);
        // Blending: learning the swapped frame once moves the posterior by the learning rate.
        let swapped = image::imageops::flip_horizontal(&frame);
        assert!(h.learn(&swapped, &points, 1.0, 18.0, 0.2, 0.2));
        let p = h.foreground_posterior([200, 30, 30]);
        assert!((p - 0.8).abs() < 1e-6, "{p}");
        assert!(ColourHistograms::new(24).is_none() && ColourHistograms::new(128).is_none());
    }
}
