//! Natural order of file names: runs of digits compare by their value, so `frame_2.png` comes
//! before `frame_10.png` whether or not the numbers are zero-padded.

use std::cmp::Ordering;

/// Compare two names naturally: digit runs by numeric value (equal values: fewer digits first,
/// `2` before `002`), other characters by their lower-case form, then the names byte-wise so
/// that the order is total.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut x, mut y) = (a.as_bytes(), b.as_bytes());
    loop {
        match (x.first(), y.first()) {
            (None, None) => return a.cmp(b),
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(p), Some(q)) if p.is_ascii_digit() && q.is_ascii_digit() => {
                let (dx, rx) = split_digits(x);
                let (dy, ry) = split_digits(y);
                let (tx, ty) = (trim_zeros(dx), trim_zeros(dy));
                // Without the leading zeros the longer run is the larger number; equal
                // lengths compare digit by digit (no overflow however long the run).
                let by_value = tx.len().cmp(&ty.len()).then_with(|| tx.cmp(ty));
                let o = by_value.then_with(|| dx.len().cmp(&dy.len()));
                if o != Ordering::Equal {
                    return o;
                }
                (x, y) = (rx, ry);
            }
            (Some(p), Some(q)) => {
                let o = p.to_ascii_lowercase().cmp(&q.to_ascii_lowercase());
                if o != Ordering::Equal {
                    return o;
                }
                (x, y) = (&x[1..], &y[1..]);
            }
        }
    }
}

fn split_digits(s: &[u8]) -> (&[u8], &[u8]) {
    let n = s.iter().take_while(|c| c.is_ascii_digit()).count();
    s.split_at(n)
}

fn trim_zeros(d: &[u8]) -> &[u8] {
    let z = d.iter().take_while(|&&c| c == b'0').count();
    &d[z..]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_sort_by_value_padded_or_not() {
        let mut v = vec![
            "frame_10.png",
            "frame_2.png",
            "frame_1.png",
            "Frame_3.png",
            "frame_0100.png",
            "frame_99.png",
            "frame_002.png",
        ];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            v,
            [
                "frame_1.png",
                "frame_2.png",
                "frame_002.png",
                "Frame_3.png",
                "frame_10.png",
                "frame_99.png",
                "frame_0100.png"
            ]
        );
    }

    #[test]
    fn digit_runs_longer_than_u64_still_compare() {
        let a = "x123456789012345678901234567890";
        let b = "x123456789012345678901234567891";
        assert_eq!(natural_cmp(a, b), Ordering::Less);
        assert_eq!(natural_cmp(b, a), Ordering::Greater);
        assert_eq!(natural_cmp(a, a), Ordering::Equal);
    }
}
