//! Test-time augmentation: the 8 rotations and flips of the crop (the dihedral group of the
//! square), run as one batch, each output mapped back onto the crop's pixels and averaged.

/// The pixel of an `s × s` image that pixel `(i, j)` of its `k`-th dihedral transform (`k < 8`:
/// `k / 4` flips left–right, then `k % 4` quarter turns) shows.
pub(super) fn dihedral_source(k: usize, i: usize, j: usize, s: usize) -> (usize, usize) {
    let (mut a, mut b) = (i, j);
    if k >= 4 {
        a = s - 1 - a;
    }
    for _ in 0..k % 4 {
        (a, b) = (b, s - 1 - a);
    }
    (a, b)
}

/// The 8 dihedral transforms of a `[C, s, s]` image, as a `[8, C, s, s]` batch.
pub(super) fn dihedral_batch(image: &[f32], s: usize) -> Vec<f32> {
    let plane = s * s;
    let channels = image.len() / plane;
    let mut out = vec![0f32; 8 * image.len()];
    for k in 0..8 {
        for j in 0..s {
            for i in 0..s {
                let (a, b) = dihedral_source(k, i, j, s);
                for c in 0..channels {
                    out[(k * channels + c) * plane + j * s + i] = image[c * plane + b * s + a];
                }
            }
        }
    }
    out
}

/// The mean of a `[8, C, s, s]` batch of outputs of [`dihedral_batch`]'s images, each pixel
/// returned to where it came from: `[C, s, s]`.
pub(super) fn dihedral_mean(outputs: &[f32], s: usize, channels: usize) -> Vec<f32> {
    let plane = s * s;
    let mut sum = vec![0f32; channels * plane];
    for k in 0..8 {
        for j in 0..s {
            for i in 0..s {
                let (a, b) = dihedral_source(k, i, j, s);
                for c in 0..channels {
                    sum[c * plane + b * s + a] += outputs[(k * channels + c) * plane + j * s + i];
                }
            }
        }
    }
    sum.iter_mut().for_each(|x| *x /= 8.0);
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dihedral_transforms_are_eight_distinct_bijections_undone_by_the_mean() {
        let s = 5;
        let mut seen = std::collections::HashSet::new();
        for k in 0..8 {
            let map: Vec<(usize, usize)> = (0..s * s)
                .map(|p| dihedral_source(k, p % s, p / s, s))
                .collect();
            let mut sorted = map.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), s * s, "transform {k} is not a bijection");
            assert!(seen.insert(map), "transform {k} repeats another");
        }
        // A network that is the identity on each image: the mean of its mapped-back outputs is
        // the input itself.
        let image: Vec<f32> = (0..3 * s * s).map(|x| (x * 7 % 11) as f32).collect();
        let batch = dihedral_batch(&image, s);
        assert_eq!(batch.len(), 8 * image.len());
        assert_eq!(
            &batch[..image.len()],
            &image[..],
            "transform 0 is the identity"
        );
        assert_eq!(dihedral_mean(&batch, s, 3), image);
    }
}
