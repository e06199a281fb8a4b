//! The camera's working range as a camera file states it (`"working_range_mm": [lo, hi]`).

use std::path::Path;

use crate::InferError;

/// The `working_range_mm` of a camera JSON file, `None` when it states none; an error naming the
/// file when it is unreadable or the range is not `0 < lo < hi`.
pub fn working_range_of_camera_file(path: &Path) -> Result<Option<[f64; 2]>, InferError> {
    let bad = |m: String| InferError::InvalidInput(format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not valid JSON ({e})")))?;
    match v.get("working_range_mm") {
        None => Ok(None),
        Some(r) => {
            let pair = r
                .as_array()
                .filter(|a| a.len() == 2)
                .and_then(|a| Some([a[0].as_f64()?, a[1].as_f64()?]));
            match pair {
                Some([lo, hi]) if lo > 0.0 && lo < hi && hi.is_finite() => Ok(Some([lo, hi])),
                _ => Err(bad(format!(
                    "working_range_mm must be [lo, hi] in mm with 0 < lo < hi, got {r}"
                ))),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_file_states_its_working_range() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("camera.json");
        std::fs::write(&p, r#"{"fx": 1, "working_range_mm": [300, 1000]}"#).unwrap();
        assert_eq!(
            working_range_of_camera_file(&p).unwrap(),
            Some([300.0, 1000.0])
        );
        std::fs::write(&p, r#"{"fx": 1}"#).unwrap();
        assert_eq!(working_range_of_camera_file(&p).unwrap(), None);
        std::fs::write(&p, r#"{"working_range_mm": [1000, 300]}"#).unwrap();
        let e = working_range_of_camera_file(&p).unwrap_err().to_string();
        assert!(
            e.contains("camera.json") && e.contains("0 < lo < hi"),
            "{e}"
        );
    }
}
