//! The box of the incus in a frame (continuous pixel coordinates: pixel (column c, row r) covers
//! `[c, c+1) × [r, r+1)`, DEVELOPERS.md), from which the zoomed crop is built.

use crate::InferError;

/// An axis-aligned box in continuous frame coordinates (x, y = left/top edge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BBox {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

/// `x,y,w,h` (`incusreg pose --bbox`): four finite numbers, the width and height positive; the
/// error names the option and quotes the text at most [`QUOTED_MAX_CHARS`](crate::QUOTED_MAX_CHARS)
/// long. Whether it lies in the frame is checked with the frame ([`BBox::check_inside`]).
impl std::str::FromStr for BBox {
    type Err = InferError;

    fn from_str(s: &str) -> Result<BBox, InferError> {
        let bad = |expected| InferError::InvalidOption {
            option: "bbox",
            value: crate::quoted(s),
            expected,
        };
        let v: Vec<f64> = s
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("four numbers x,y,w,h"))?;
        if v.len() != 4 {
            return Err(bad("four numbers x,y,w,h"));
        }
        BBox::new(v[0], v[1], v[2], v[3])
            .map_err(|_| bad("a finite box x,y,w,h with positive width and height"))
    }
}

impl BBox {
    /// A finite box of positive size.
    pub fn new(x: f64, y: f64, w: f64, h: f64) -> Result<BBox, InferError> {
        if !(x.is_finite() && y.is_finite() && w.is_finite() && h.is_finite())
            || w <= 0.0
            || h <= 0.0
        {
            return Err(InferError::InvalidInput(format!(
                "bbox {},{},{},{} must be finite with positive width and height",
                crate::shown(x),
                crate::shown(y),
                crate::shown(w),
                crate::shown(h)
            )));
        }
        Ok(BBox { x, y, w, h })
    }

    /// Errors unless the box overlaps the frame `[0, width) × [0, height)` and is no larger
    /// than it: a box of 1e300 pixels or one beside the frame parses, and then zooms the crop
    /// onto nothing.
    pub fn check_inside(&self, width: u32, height: u32) -> Result<(), InferError> {
        if self.overlaps(width, height) && self.w <= width as f64 && self.h <= height as f64 {
            return Ok(());
        }
        Err(InferError::InvalidInput(format!(
            "bbox {},{},{},{}: expected a box overlapping the {width}×{height} frame and no larger than it",
            crate::shown(self.x),
            crate::shown(self.y),
            crate::shown(self.w),
            crate::shown(self.h),
        )))
    }

    /// Whether the box overlaps the frame `[0, width) × [0, height)`.
    pub fn overlaps(&self, width: u32, height: u32) -> bool {
        self.x < width as f64
            && self.y < height as f64
            && self.x + self.w > 0.0
            && self.y + self.h > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bbox_parsing_rejects_bad_text() {
        assert_eq!(
            "1,2,3,4".parse::<BBox>().unwrap(),
            BBox {
                x: 1.0,
                y: 2.0,
                w: 3.0,
                h: 4.0
            }
        );
        let e = "1,2,3".parse::<BBox>().unwrap_err().to_string();
        assert_eq!(e, "bbox \"1,2,3\": expected four numbers x,y,w,h");
        assert!("1,2,0,4".parse::<BBox>().is_err());
        assert!("a,b,c,d".parse::<BBox>().is_err());
        assert!("1,2,nan,4".parse::<BBox>().is_err());
        let long = format!("1,2,3,{}", "9".repeat(400));
        let e = long.parse::<BBox>().unwrap_err().to_string();
        assert!(e.len() < 120, "{e}");
    }

    #[test]
    fn a_box_must_overlap_the_frame_and_fit_in_it() {
        let inside = BBox::new(10.0, 10.0, 50.0, 50.0).unwrap();
        assert!(inside.check_inside(640, 480).is_ok());
        // Half outside at the edge is a box of an incus at the edge.
        assert!(
            BBox::new(-20.0, 400.0, 50.0, 100.0)
                .unwrap()
                .check_inside(640, 480)
                .is_ok()
        );
        let beside = BBox::new(700.0, 10.0, 50.0, 50.0).unwrap();
        assert_eq!(
            beside.check_inside(640, 480).unwrap_err().to_string(),
            "bbox 700,10,50,50: expected a box overlapping the 640×480 frame and no larger than it"
        );
        let huge = BBox::new(0.0, 0.0, 1e300, 10.0).unwrap();
        assert!(
            huge.check_inside(640, 480)
                .unwrap_err()
                .to_string()
                .contains("1e300")
        );
    }
}
