//! Y′CbCr 4:2:0 ↔ R′G′B′ (H.264 Annex E.2.1, equations E-7 to E-28), for the matrices a stream's
//! VUI can name. The streams this crate writes are BT.601, limited range, and say so in their
//! VUI; a stream that names no matrix is read as BT.601 too, as ffmpeg does (what it writes when
//! it converts RGB frames without being told otherwise).

/// The Y′CbCr matrix (`matrix_coefficients`, Table E-5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Matrix {
    /// BT.601 (codes 5, 6), and every code this crate does not know (2 = unspecified).
    #[default]
    Bt601,
    /// BT.709 (code 1).
    Bt709,
    /// BT.2020 non-constant luminance (codes 9, 10 read as 9).
    Bt2020,
}

impl Matrix {
    pub fn from_code(code: u8) -> Matrix {
        match code {
            1 => Matrix::Bt709,
            9 | 10 => Matrix::Bt2020,
            _ => Matrix::Bt601,
        }
    }

    /// (K_R, K_B) of equation E-7.
    fn kr_kb(self) -> (f64, f64) {
        match self {
            Matrix::Bt601 => (0.299, 0.114),
            Matrix::Bt709 => (0.2126, 0.0722),
            Matrix::Bt2020 => (0.2627, 0.0593),
        }
    }
}

/// How a stream's samples map to colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ColourSpace {
    pub matrix: Matrix,
    /// `video_full_range_flag`: Y′ and Cb, Cr use 0–255 rather than 16–235 and 16–240.
    pub full_range: bool,
}

const SHIFT: u32 = 16;
const HALF: i32 = 1 << (SHIFT - 1);

/// Fixed-point coefficients (×2^16) of one colour space's Y′CbCr → R′G′B′ conversion.
#[derive(Debug, Clone, Copy)]
struct ToRgb {
    y_offset: i32,
    y_scale: i32,
    cr_r: i32,
    cb_g: i32,
    cr_g: i32,
    cb_b: i32,
}

impl ToRgb {
    fn new(cs: ColourSpace) -> ToRgb {
        let (kr, kb) = cs.matrix.kr_kb();
        let kg = 1.0 - kr - kb;
        let (y_offset, y_scale, c_scale) = if cs.full_range {
            (0, 1.0, 1.0)
        } else {
            (16, 255.0 / 219.0, 255.0 / 224.0)
        };
        let fix = |v: f64| (v * (1 << SHIFT) as f64).round() as i32;
        ToRgb {
            y_offset,
            y_scale: fix(y_scale),
            cr_r: fix(2.0 * (1.0 - kr) * c_scale),
            cb_g: fix(2.0 * kb * (1.0 - kb) / kg * c_scale),
            cr_g: fix(2.0 * kr * (1.0 - kr) / kg * c_scale),
            cb_b: fix(2.0 * (1.0 - kb) * c_scale),
        }
    }
}

#[inline]
fn clamp_u8(v: i32) -> u8 {
    ((v + HALF) >> SHIFT).clamp(0, 255) as u8
}

/// Planes of a decoded 4:2:0 picture.
pub struct Yuv420<'a> {
    pub y: &'a [u8],
    pub u: &'a [u8],
    pub v: &'a [u8],
    /// Row strides of the Y plane and of the two chroma planes.
    pub y_stride: usize,
    pub c_stride: usize,
    pub width: usize,
    pub height: usize,
}

/// Convert to interleaved RGB (`out.len() == 3 · width · height`); each chroma sample covers its
/// 2×2 block of luma samples (nearest, no interpolation between chroma sites).
pub fn yuv420_to_rgb(p: &Yuv420<'_>, cs: ColourSpace, out: &mut [u8]) {
    let c = ToRgb::new(cs);
    let (w, h) = (p.width, p.height);
    assert_eq!(out.len(), 3 * w * h, "RGB buffer of the wrong size");
    for (row, line) in out.chunks_exact_mut(3 * w).enumerate() {
        let ys = &p.y[row * p.y_stride..][..w];
        let us = &p.u[(row / 2) * p.c_stride..][..w.div_ceil(2)];
        let vs = &p.v[(row / 2) * p.c_stride..][..w.div_ceil(2)];
        for (x, px) in line.chunks_exact_mut(3).enumerate() {
            let yv = (ys[x] as i32 - c.y_offset) * c.y_scale;
            let cb = us[x / 2] as i32 - 128;
            let cr = vs[x / 2] as i32 - 128;
            px[0] = clamp_u8(yv + c.cr_r * cr);
            px[1] = clamp_u8(yv - c.cb_g * cb - c.cr_g * cr);
            px[2] = clamp_u8(yv + c.cb_b * cb);
        }
    }
    debug_assert!(h == 0 || p.y.len() >= (h - 1) * p.y_stride + w);
}

/// Convert interleaved RGB of even `width × height` to planar 4:2:0 (Y plane, then U, then V,
/// without padding), each chroma sample from the mean of its 2×2 block, rounded.
pub fn rgb_to_yuv420(rgb: &[u8], width: usize, height: usize, cs: ColourSpace, out: &mut Vec<u8>) {
    assert!(
        width.is_multiple_of(2) && height.is_multiple_of(2),
        "4:2:0 needs even sides"
    );
    assert_eq!(
        rgb.len(),
        3 * width * height,
        "RGB buffer of the wrong size"
    );
    let (kr, kb) = cs.matrix.kr_kb();
    let kg = 1.0 - kr - kb;
    let (y_off, y_range, c_range) = if cs.full_range {
        (0.0, 255.0, 255.0)
    } else {
        (16.0, 219.0, 224.0)
    };
    let fix = |v: f64| (v * (1 << SHIFT) as f64).round() as i32;
    // Y′ = offset + range/255 · (K_R R′ + K_G G′ + K_B B′); chroma from E-9, E-10 inverted.
    let s = y_range / 255.0;
    let (yr, yg, yb) = (fix(kr * s), fix(kg * s), fix(kb * s));
    let t = c_range / 255.0;
    let (ur, ug, ub) = (
        fix(-kr / (2.0 * (1.0 - kb)) * t),
        fix(-kg / (2.0 * (1.0 - kb)) * t),
        fix(0.5 * t),
    );
    let (vr, vg, vb) = (
        fix(0.5 * t),
        fix(-kg / (2.0 * (1.0 - kr)) * t),
        fix(-kb / (2.0 * (1.0 - kr)) * t),
    );
    let y_off = fix(y_off);
    let (cw, ch) = (width / 2, height / 2);
    out.clear();
    out.resize(width * height + 2 * cw * ch, 0);
    let (yp, uv) = out.split_at_mut(width * height);
    let (up, vp) = uv.split_at_mut(cw * ch);
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        let (r, g, b) = (px[0] as i32, px[1] as i32, px[2] as i32);
        yp[i] = clamp_u8(y_off + yr * r + yg * g + yb * b);
    }
    let at = |x: usize, y: usize, k: usize| rgb[3 * (y * width + x) + k] as i32;
    for cy in 0..ch {
        for cx in 0..cw {
            let (x, y) = (2 * cx, 2 * cy);
            // Sums of four samples: the coefficients take the mean with a shift of two more bits.
            let sum = |k| at(x, y, k) + at(x + 1, y, k) + at(x, y + 1, k) + at(x + 1, y + 1, k);
            let (r, g, b) = (sum(0), sum(1), sum(2));
            let round =
                |v: i32| (((v + (1 << (SHIFT + 1))) >> (SHIFT + 2)) + 128).clamp(0, 255) as u8;
            up[cy * cw + cx] = round(ur * r + ug * g + ub * b);
            vp[cy * cw + cx] = round(vr * r + vg * g + vb * b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spaces() -> Vec<ColourSpace> {
        let mut v = Vec::new();
        for matrix in [Matrix::Bt601, Matrix::Bt709, Matrix::Bt2020] {
            for full_range in [false, true] {
                v.push(ColourSpace { matrix, full_range });
            }
        }
        v
    }

    #[test]
    fn flat_colours_round_trip_within_quantisation() {
        // Flat 2×2 blocks: no chroma subsampling loss, only the 8-bit Y′CbCr quantisation (limited
        // range has 219 / 224 levels: at most ~1.2 RGB levels per Y′CbCr step).
        for cs in spaces() {
            let mut worst = 0;
            for r in (0..=255).step_by(15) {
                for g in (0..=255).step_by(15) {
                    for b in (0..=255).step_by(15) {
                        let rgb: Vec<u8> = [r as u8, g as u8, b as u8].repeat(4);
                        let mut yuv = Vec::new();
                        rgb_to_yuv420(&rgb, 2, 2, cs, &mut yuv);
                        let p = Yuv420 {
                            y: &yuv[..4],
                            u: &yuv[4..5],
                            v: &yuv[5..6],
                            y_stride: 2,
                            c_stride: 1,
                            width: 2,
                            height: 2,
                        };
                        let mut back = vec![0u8; 12];
                        yuv420_to_rgb(&p, cs, &mut back);
                        for (a, b) in rgb.iter().zip(&back) {
                            worst = worst.max((*a as i32 - *b as i32).abs());
                        }
                    }
                }
            }
            assert!(worst <= 3, "{cs:?}: worst round-trip error {worst}");
        }
    }

    #[test]
    fn grey_is_grey_and_limited_range_uses_16_to_235() {
        let cs = ColourSpace::default();
        let mut yuv = Vec::new();
        rgb_to_yuv420(&[0u8; 12], 2, 2, cs, &mut yuv);
        assert_eq!(yuv, [16, 16, 16, 16, 128, 128]);
        rgb_to_yuv420(&[255u8; 12], 2, 2, cs, &mut yuv);
        assert_eq!(yuv, [235, 235, 235, 235, 128, 128]);
        let p = Yuv420 {
            y: &[126, 126, 126, 126],
            u: &[128],
            v: &[128],
            y_stride: 2,
            c_stride: 1,
            width: 2,
            height: 2,
        };
        let mut out = [0u8; 12];
        yuv420_to_rgb(&p, cs, &mut out);
        assert!(out.iter().all(|&v| v == 128), "{out:?}");
    }
}
