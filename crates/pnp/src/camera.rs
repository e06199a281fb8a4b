use nalgebra::{Matrix3, Point2, Vector3};

use crate::PnpError;

/// Pinhole intrinsics without distortion, plus the image size they belong to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl Intrinsics {
    /// The surgical microscope of the shared cases: f = 50,000 px.
    pub const MICROSCOPE_FOCAL_PX: f64 = 50_000.0;

    /// Validated constructor: focal lengths finite and positive, principal point finite.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Result<Self, PnpError> {
        let k = Intrinsics { fx, fy, cx, cy, width, height };
        k.validate()?;
        Ok(k)
    }

    /// The microscope default for an image size: f = 50,000 px, principal point at the image centre.
    pub fn microscope(width: u32, height: u32) -> Self {
        Intrinsics {
            fx: Self::MICROSCOPE_FOCAL_PX,
            fy: Self::MICROSCOPE_FOCAL_PX,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
            width,
            height,
        }
    }

    pub fn validate(&self) -> Result<(), PnpError> {
        if !(self.fx.is_finite() && self.fy.is_finite() && self.fx > 0.0 && self.fy > 0.0) {
            return Err(PnpError::InvalidCamera(format!(
                "focal lengths must be finite and positive (fx = {}, fy = {})",
                self.fx, self.fy
            )));
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(PnpError::InvalidCamera("principal point is not finite".into()));
        }
        Ok(())
    }

    /// The 3×3 camera matrix K.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Project a camera-frame point; `None` when it is not in front of the camera (z ≤ 0).
    pub fn project(&self, p_cam: &Vector3<f64>) -> Option<Point2<f64>> {
        if p_cam.z <= 0.0 || !p_cam.z.is_finite() {
            return None;
        }
        Some(Point2::new(
            self.fx * p_cam.x / p_cam.z + self.cx,
            self.fy * p_cam.y / p_cam.z + self.cy,
        ))
    }

    /// The normalised ray direction `(x/z, y/z, 1)` through continuous pixel coordinates.
    pub fn unproject(&self, uv: &Point2<f64>) -> Vector3<f64> {
        Vector3::new((uv.x - self.cx) / self.fx, (uv.y - self.cy) / self.fy, 1.0)
    }
}
