//! Summary statistics of error samples.

use serde::Serialize;

/// Mean, median, quartiles and extremes of a sample; `None` fields for an empty sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    pub count: usize,
    pub mean: f64,
    pub median: f64,
    pub q1: f64,
    pub q3: f64,
    pub min: f64,
    pub max: f64,
}

impl Summary {
    /// Summarise the finite values of `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Summary> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        Some(Summary {
            count: n,
            mean: v.iter().sum::<f64>() / n as f64,
            median: quantile(&v, 0.5),
            q1: quantile(&v, 0.25),
            q3: quantile(&v, 0.75),
            min: v[0],
            max: v[n - 1],
        })
    }
}

/// Linear-interpolation quantile of sorted data (numpy's default, "linear").
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy_linear_interpolation() {
        // numpy.quantile([1, 2, 3, 4, 10], [0.25, 0.5, 0.75]) == [2, 3, 4]; mean 4
        let s = Summary::of(&[10.0, 1.0, 3.0, 2.0, 4.0]).unwrap();
        assert_eq!(
            (s.q1, s.median, s.q3, s.mean, s.min, s.max),
            (2.0, 3.0, 4.0, 4.0, 1.0, 10.0)
        );
        // numpy.quantile([1, 2, 3, 4], 0.5) == 2.5, 0.25 -> 1.75
        let s = Summary::of(&[4.0, 3.0, 2.0, 1.0]).unwrap();
        assert_eq!((s.q1, s.median), (1.75, 2.5));
    }

    #[test]
    fn non_finite_values_are_left_out_and_empty_gives_none() {
        assert_eq!(Summary::of(&[f64::NAN, 2.0]).unwrap().count, 1);
        assert!(Summary::of(&[]).is_none());
        assert!(Summary::of(&[f64::INFINITY]).is_none());
    }
}
