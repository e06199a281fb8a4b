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

impl BBox {
    /// A finite box of positive size.
    pub fn new(x: f64, y: f64, w: f64, h: f64) -> Result<BBox, InferError> {
        if !(x.is_finite() && y.is_finite() && w.is_finite() && h.is_finite())
            || w <= 0.0
            || h <= 0.0
        {
            return Err(InferError::InvalidInput(format!(
                "bbox {x},{y},{w},{h} must be finite with positive width and height"
            )));
        }
        Ok(BBox { x, y, w, h })
    }

    /// Parse `x,y,w,h`; the error quotes the text (the caller names where it came from).
    pub fn parse(s: &str) -> Result<BBox, InferError> {
        let v: Vec<f64> = s
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| {
                InferError::InvalidInput(format!("{s:?}: expected four numbers x,y,w,h"))
            })?;
        if v.len() != 4 {
            return Err(InferError::InvalidInput(format!(
                "{s:?}: expected four numbers x,y,w,h"
            )));
        }
        BBox::new(v[0], v[1], v[2], v[3]).map_err(|_| {
            InferError::InvalidInput(format!(
                "{s:?}: expected a finite box with positive width and height"
            ))
        })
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
            BBox::parse("1,2,3,4").unwrap(),
            BBox {
                x: 1.0,
                y: 2.0,
                w: 3.0,
                h: 4.0
            }
        );
        let e = BBox::parse("1,2,3").unwrap_err().to_string();
        assert_eq!(e, "\"1,2,3\": expected four numbers x,y,w,h");
        assert!(BBox::parse("1,2,0,4").is_err());
        assert!(BBox::parse("a,b,c,d").is_err());
        assert!(BBox::parse("1,2,nan,4").is_err());
    }
}
