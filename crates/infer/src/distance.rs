//! Exact Euclidean distance transforms on pixel grids (Felzenszwalb & Huttenlocher, "Distance
//! transforms of sampled functions", Theory of Computing 8, 2012): the nearest feature pixel of
//! every pixel, for the facial-recess cue (`crate::recess`) and the predicted silhouette's signed
//! distance (`crate::silhouette`).

/// For every pixel of a `width × height` grid, the index of the nearest `true` pixel of `mask`
/// (exact Euclidean); `None` when the mask is empty.
pub(crate) fn nearest_feature(mask: &[bool], width: usize, height: usize) -> Option<Vec<u32>> {
    if !mask.iter().any(|&m| m) {
        return None;
    }
    const INF: f64 = 1e20;
    // Pass 1, columns: nearest feature row per pixel along its column.
    let mut col_d = vec![INF; width * height];
    let mut col_row = vec![0u32; width * height];
    let mut f = vec![0f64; height];
    let mut d = vec![0f64; height];
    let mut arg = vec![0usize; height];
    for x in 0..width {
        for y in 0..height {
            f[y] = if mask[y * width + x] { 0.0 } else { INF };
        }
        dt1(&f, &mut d, &mut arg);
        for y in 0..height {
            col_d[y * width + x] = d[y];
            col_row[y * width + x] = arg[y] as u32;
        }
    }
    // Pass 2, rows over the column distances.
    let mut out = vec![0u32; width * height];
    let mut f = vec![0f64; width];
    let mut d = vec![0f64; width];
    let mut arg = vec![0usize; width];
    for y in 0..height {
        f.copy_from_slice(&col_d[y * width..(y + 1) * width]);
        dt1(&f, &mut d, &mut arg);
        for x in 0..width {
            let sx = arg[x];
            out[y * width + x] = col_row[y * width + sx] * width as u32 + sx as u32;
        }
    }
    Some(out)
}

/// 1D squared-distance transform `d[q] = min_p (q − p)² + f[p]` by the lower envelope of
/// parabolas (Felzenszwalb & Huttenlocher 2012, Algorithm 1), with the minimising `p`.
fn dt1(f: &[f64], d: &mut [f64], arg: &mut [usize]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0f64; n + 1];
    let mut k = 0usize;
    // Parabolas rooted at +∞ (no feature on the line yet) never enter the envelope.
    let first = match (0..n).find(|&q| f[q] < 1e19) {
        Some(q) => q,
        None => {
            d.iter_mut().for_each(|x| *x = 1e20);
            arg.iter_mut().for_each(|a| *a = 0);
            return;
        }
    };
    v[0] = first;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in first + 1..n {
        if f[q] >= 1e19 {
            continue;
        }
        let qf = q as f64;
        loop {
            let p = v[k] as f64;
            let s = ((f[q] + qf * qf) - (f[v[k]] + p * p)) / (2.0 * qf - 2.0 * p);
            // z[0] = −∞, so the envelope never empties.
            if s <= z[k] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    let mut k = 0usize;
    for q in 0..n {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        d[q] = (q as f64 - p as f64).powi(2) + f[p];
        arg[q] = p;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_feature_is_the_brute_force_nearest() {
        let (w, h) = (23, 17);
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        for density in [1, 5, 40] {
            let mask: Vec<bool> = (0..w * h).map(|_| next() % 100 < density).collect();
            if !mask.iter().any(|&m| m) {
                continue;
            }
            let near = nearest_feature(&mask, w, h).unwrap();
            for p in 0..w * h {
                let (x, y) = ((p % w) as i64, (p / w) as i64);
                let d2 = |q: usize| {
                    let (a, b) = ((q % w) as i64, (q / w) as i64);
                    (a - x).pow(2) + (b - y).pow(2)
                };
                let best = (0..w * h).filter(|&q| mask[q]).map(d2).min().unwrap();
                assert!(mask[near[p] as usize], "pixel {p}: not a feature");
                assert_eq!(d2(near[p] as usize), best, "pixel {p}, density {density}");
            }
        }
        assert!(nearest_feature(&vec![false; w * h], w, h).is_none());
    }
}
