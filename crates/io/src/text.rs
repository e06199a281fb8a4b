//! How an error message states a user's value: short, so a message stays one line however long
//! the token in the file or option was (issue 32: a 300-digit number, a pasted file, a 1e300
//! determinant written out in full).

/// The most characters of a user's value an error message quotes: a 300-digit number or a
/// pasted file in an option is named by its start, and the message stays one short line.
pub const QUOTED_MAX_CHARS: usize = 40;

/// `text` as an error message quotes it: at most [`QUOTED_MAX_CHARS`] characters, "…" marking
/// the cut.
pub fn quoted(text: &str) -> String {
    let mut chars = text.chars();
    let head: String = chars.by_ref().take(QUOTED_MAX_CHARS).collect();
    if chars.next().is_some() {
        format!("{:?}", head + "…")
    } else {
        format!("{head:?}")
    }
}

/// A number as an error message states it: `Display` when that is short, else the exponent
/// form (`f64`'s `Display` writes 1e300 as 301 digits and 5e-324 as 324).
pub fn shown(x: f64) -> String {
    let plain = x.to_string();
    if plain.len() <= 20 {
        plain
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_values_and_numbers_stay_short() {
        assert_eq!(quoted("450,0.1"), "\"450,0.1\"");
        let long = "9".repeat(300);
        let q = quoted(&long);
        assert_eq!(q, format!("\"{}…\"", "9".repeat(QUOTED_MAX_CHARS)));
        assert_eq!(shown(0.5), "0.5");
        assert_eq!(shown(1e300), "1e300");
        assert_eq!(shown(5e-324), "5e-324");
        assert_eq!(shown(f64::NAN), "NaN");
        assert_eq!(shown(f64::NEG_INFINITY), "-inf");
    }
}
