//! Procedural textures for rendered sequences: value noise (lattice values from a hash of the
//! seed and the cell, smoothly interpolated; Perlin, "An image synthesizer", SIGGRAPH 1985)
//! summed over octaves, for tissue behind the meshes and for the bone's albedo.

/// A hash of a lattice point to [0, 1).
fn lattice(seed: u64, x: i64, y: i64, z: i64) -> f64 {
    let mut h = seed
        ^ (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn fade(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Value noise in [0, 1) at a 3D point (unit lattice).
pub fn value_noise(seed: u64, p: [f64; 3]) -> f64 {
    let base = p.map(|v| v.floor());
    let f = [p[0] - base[0], p[1] - base[1], p[2] - base[2]].map(fade);
    let b = base.map(|v| v as i64);
    let mut acc = 0.0;
    for corner in 0..8 {
        let d = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
        let w: f64 = (0..3)
            .map(|k| if d[k] == 1 { f[k] } else { 1.0 - f[k] })
            .product();
        acc += w * lattice(
            seed,
            b[0] + d[0] as i64,
            b[1] + d[1] as i64,
            b[2] + d[2] as i64,
        );
    }
    acc
}

/// Fractal sum of `octaves` octaves (each twice the frequency, half the weight), in [0, 1).
pub fn fbm(seed: u64, p: [f64; 3], octaves: u32) -> f64 {
    let (mut sum, mut weight, mut total, mut f) = (0.0, 1.0, 0.0, 1.0);
    for o in 0..octaves {
        sum += weight * value_noise(seed.wrapping_add(o as u64), p.map(|v| v * f));
        total += weight;
        weight *= 0.5;
        f *= 2.0;
    }
    sum / total
}

/// Moist tissue seen through the microscope: dark red to pink, with finer mottling; `scale_px`
/// is the size of its largest features.
pub fn tissue(seed: u64, width: u32, height: u32, scale_px: f64) -> Vec<f32> {
    let dark = [110.0, 38.0, 42.0];
    let light = [212.0, 128.0, 120.0];
    let mut out = Vec::with_capacity(3 * width as usize * height as usize);
    for y in 0..height {
        for x in 0..width {
            let p = [x as f64 / scale_px, y as f64 / scale_px, 0.5];
            let t = fbm(seed, p, 5);
            // A second field gives thin darker streaks (vessels) where it crosses its middle.
            let v = fbm(seed ^ 0xA5A5, [p[0] * 1.7, p[1] * 1.7, 3.5], 3);
            let vessel = (1.0 - ((v - 0.5).abs() / 0.03)).max(0.0);
            let s = (t * 1.6 - 0.3).clamp(0.0, 1.0) * (1.0 - 0.5 * vessel);
            for c in 0..3 {
                out.push((dark[c] + (light[c] - dark[c]) * s) as f32);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_continuous_bounded_and_seeded() {
        for i in 0..200 {
            let p = [i as f64 * 0.137, i as f64 * 0.071, 0.3];
            let v = fbm(7, p, 4);
            assert!((0.0..1.0).contains(&v));
            let q = [p[0] + 1e-4, p[1], p[2]];
            assert!((fbm(7, q, 4) - v).abs() < 1e-2);
        }
        assert_ne!(value_noise(1, [0.5; 3]), value_noise(2, [0.5; 3]));
        assert_eq!(value_noise(1, [0.5; 3]), value_noise(1, [0.5; 3]));
    }
}
