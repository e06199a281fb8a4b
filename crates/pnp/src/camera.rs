use std::path::Path;

use nalgebra::{Matrix3, Point2, Vector3};
use serde_json::Value;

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
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
    ) -> Result<Self, PnpError> {
        let k = Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        };
        k.validate()?;
        Ok(k)
    }

    /// The largest image side (px) a camera file may describe: 16,384, so at most 2²⁸ pixels
    /// (768 MiB as RGB). Checked before any buffer of the image's size is made.
    pub const MAX_IMAGE_SIDE: u32 = 16_384;
    /// The range of a camera file's focal lengths (px). Below 1 px a 16,384-px image would span
    /// more than 179.99°; above 10⁸ px (2,000× the microscope's) less than 0.01° — neither is a
    /// camera, and both push normalised image coordinates toward overflow or underflow.
    pub const FOCAL_RANGE_PX: (f64, f64) = (1.0, 1e8);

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
                "focal lengths must be finite and positive (fx = {:.3e}, fy = {:.3e})",
                self.fx, self.fy
            )));
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(PnpError::InvalidCamera(
                "principal point is not finite".into(),
            ));
        }
        Ok(())
    }

    /// The checks a camera of a whole frame passes (every camera file is held to them):
    /// [`Intrinsics::validate`], an image of 1 to [`Intrinsics::MAX_IMAGE_SIDE`] pixels a side,
    /// focal lengths within [`Intrinsics::FOCAL_RANGE_PX`], and the principal point within one
    /// image size of the image (`cx ∈ [−width, 2·width]`, `cy ∈ [−height, 2·height]`: a real
    /// optical axis meets the sensor; a crop of a larger sensor may move it off the crop, not
    /// further). Numbers in the messages are printed with 4 significant digits.
    pub fn validate_frame(&self) -> Result<(), PnpError> {
        self.validate()?;
        let max = Self::MAX_IMAGE_SIDE;
        if self.width == 0 || self.height == 0 || self.width > max || self.height > max {
            return Err(PnpError::InvalidCamera(format!(
                "the image size {}×{} is outside 1–{max} pixels a side",
                self.width, self.height
            )));
        }
        self.validate_focal_lengths()?;
        let (w, h) = (self.width as f64, self.height as f64);
        for (name, c, side) in [("cx", self.cx, w), ("cy", self.cy, h)] {
            if !(-side..=2.0 * side).contains(&c) {
                return Err(PnpError::InvalidCamera(format!(
                    "the principal point {name} = {c:.3e} px is more than one image size ({side} px) outside the image"
                )));
            }
        }
        Ok(())
    }

    /// The focal lengths within [`Intrinsics::FOCAL_RANGE_PX`]: the part of
    /// [`Intrinsics::validate_frame`] that does not depend on the image size (a caller that learns
    /// the size from its first frame checks this much up front).
    pub fn validate_focal_lengths(&self) -> Result<(), PnpError> {
        let (lo, hi) = Self::FOCAL_RANGE_PX;
        for (name, f) in [("fx", self.fx), ("fy", self.fy)] {
            if !(lo..=hi).contains(&f) {
                return Err(PnpError::InvalidCamera(format!(
                    "{name} = {f:.3e} px is outside [{lo}, {hi:e}] px"
                )));
            }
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

    /// The camera of the image resampled at 1/`factor` of its resolution, output pixel (i, j)
    /// covering input pixels [f i, f (i + 1)) × [f j, f (j + 1)): continuous coordinates scale by
    /// exactly 1/f (K becomes diag(1/f, 1/f, 1) K), whatever whole-pixel size the resampled image
    /// has, which the caller states (`width`, `height`: padded up or cut down).
    pub fn downscaled(&self, factor: u32, width: u32, height: u32) -> Intrinsics {
        let f = factor as f64;
        Intrinsics {
            fx: self.fx / f,
            fy: self.fy / f,
            cx: self.cx / f,
            cy: self.cy / f,
            width,
            height,
        }
    }

    /// The normalised ray direction `(x/z, y/z, 1)` through continuous pixel coordinates.
    pub fn unproject(&self, uv: &Point2<f64>) -> Vector3<f64> {
        Vector3::new((uv.x - self.cx) / self.fx, (uv.y - self.cy) / self.fy, 1.0)
    }
}

/// Reading and writing intrinsics as JSON.
///
/// Accepted layouts (a file may hold several, e.g. `fx`… beside `K`, only if they agree: a file
/// whose layouts disagree is refused, naming both, rather than one silently winning):
/// - BOP `camera.json`: `{"fx", "fy", "cx", "cy", "width", "height"}` (extra keys such as
///   `depth_scale` are ignored);
/// - the shared cases' `camera.json`: `{"K": [[fx,0,cx],[0,fy,cy],[0,0,1]], "image_size_wh": [w,h]}`;
/// - BOP `scene_camera.json`-style `{"cam_K": [9 row-major], "width", "height"}`.
impl Intrinsics {
    /// Read intrinsics from a JSON file; errors name the file.
    pub fn read_json(path: impl AsRef<Path>) -> Result<Self, PnpError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| PnpError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// Parse intrinsics from JSON text; `path` is only used to name the source in errors.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, PnpError> {
        let parse_err = |message: String| PnpError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let v: Value =
            serde_json::from_str(text).map_err(|e| parse_err(format!("not valid JSON: {e}")))?;
        Self::from_json_value(&v, path)
    }

    /// Intrinsics from a parsed JSON value (one of the layouts above); `path` is only used to
    /// name the source in errors.
    pub fn from_json_value(v: &Value, path: &Path) -> Result<Self, PnpError> {
        let parse_err = |message: String| PnpError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let obj = v
            .as_object()
            .ok_or_else(|| parse_err("expected a JSON object with camera intrinsics".into()))?;
        let num = |key: &str| -> Result<Option<f64>, PnpError> {
            match obj.get(key) {
                None => Ok(None),
                Some(x) => x
                    .as_f64()
                    .map(Some)
                    .ok_or_else(|| parse_err(format!("\"{key}\" must be a number"))),
            }
        };
        let size = |key_w: &str, key_h: &str| -> Result<Option<(u32, u32)>, PnpError> {
            if let Some(wh) = obj.get("image_size_wh") {
                let a = json_numbers(wh).filter(|a| a.len() == 2).ok_or_else(|| {
                    parse_err("\"image_size_wh\" must be an array of two numbers".into())
                })?;
                let wh = (
                    to_size(a[0], "width", &parse_err)?,
                    to_size(a[1], "height", &parse_err)?,
                );
                if let (Some(w), Some(h)) = (num(key_w)?, num(key_h)?)
                    && (w, h) != (f64::from(wh.0), f64::from(wh.1))
                {
                    return Err(parse_err(format!(
                        "\"image_size_wh\" {}×{} and \"width\" / \"height\" {w}×{h} disagree: give one",
                        wh.0, wh.1
                    )));
                }
                return Ok(Some(wh));
            }
            match (num(key_w)?, num(key_h)?) {
                (Some(w), Some(h)) => Ok(Some((
                    to_size(w, "width", &parse_err)?,
                    to_size(h, "height", &parse_err)?,
                ))),
                (None, None) => Ok(None),
                _ => Err(parse_err("both \"width\" and \"height\" are needed".into())),
            }
        };

        let mut layouts: Vec<(&str, Matrix3<f64>)> = Vec::new();
        if let (Some(fx), Some(fy), Some(cx), Some(cy)) =
            (num("fx")?, num("fy")?, num("cx")?, num("cy")?)
        {
            layouts.push((
                "\"fx\", \"fy\", \"cx\", \"cy\"",
                Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0),
            ));
        }
        for key in ["K", "cam_K"] {
            if let Some(kv) = obj.get(key) {
                let m = json_matrix3(kv).ok_or_else(|| {
                    parse_err(format!(
                        "\"{key}\" must be a 3×3 array or 9 numbers (row-major)"
                    ))
                })?;
                layouts.push((if key == "K" { "\"K\"" } else { "\"cam_K\"" }, m));
            }
        }
        // Agreement to a part in 10⁹: two writers' decimal forms of one K are the same camera.
        let differ = |a: &Matrix3<f64>, b: &Matrix3<f64>| {
            a.iter()
                .zip(b.iter())
                .any(|(x, y)| (x - y).abs() > 1e-9 * x.abs().max(y.abs()).max(1.0))
        };
        if let Some((name, m)) = layouts
            .iter()
            .skip(1)
            .find(|(_, m)| differ(m, &layouts[0].1))
        {
            let f = |m: &Matrix3<f64>| {
                format!(
                    "fx {} fy {} cx {} cy {}",
                    m[(0, 0)],
                    m[(1, 1)],
                    m[(0, 2)],
                    m[(1, 2)]
                )
            };
            return Err(parse_err(format!(
                "{} ({}) and {name} ({}) disagree: give one",
                layouts[0].0,
                f(&layouts[0].1),
                f(m)
            )));
        }
        let k = if let Some((_, m)) = layouts.first() {
            *m
        } else {
            // Some of fx, fy, cx, cy given: the ones left out are the mistake, named.
            let missing: Vec<String> = ["fx", "fy", "cx", "cy"]
                .into_iter()
                .filter(|key| !obj.contains_key(*key))
                .map(|key| format!("\"{key}\""))
                .collect();
            return Err(parse_err(if missing.len() < 4 {
                format!(
                    "no intrinsics found: {} missing (expected \"fx\", \"fy\", \"cx\", \"cy\" or a \"K\" / \"cam_K\" matrix)",
                    missing.join(", ")
                )
            } else {
                "no intrinsics found: expected \"fx\", \"fy\", \"cx\", \"cy\" or a \"K\" / \"cam_K\" matrix".into()
            }));
        };
        let (width, height) = size("width", "height")?.ok_or_else(|| {
            parse_err(
                "no image size: expected \"width\" and \"height\" or \"image_size_wh\"".into(),
            )
        })?;
        Self::from_matrix(&k, width, height)
            .and_then(|k| k.validate_frame().map(|()| k))
            .map_err(|e| parse_err(e.to_string()))
    }

    /// Intrinsics from a camera matrix, which must be `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`
    /// (zero skew: the solvers and the renderer assume it).
    pub fn from_matrix(k: &Matrix3<f64>, width: u32, height: u32) -> Result<Self, PnpError> {
        if !k.iter().all(|x| x.is_finite()) {
            return Err(PnpError::InvalidCamera("K has non-finite entries".into()));
        }
        if k[(0, 1)] != 0.0
            || k[(1, 0)] != 0.0
            || k[(2, 0)] != 0.0
            || k[(2, 1)] != 0.0
            || k[(2, 2)] != 1.0
        {
            return Err(PnpError::InvalidCamera(
                "K must have the form [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)".into(),
            ));
        }
        Self::new(k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)], width, height)
    }

    /// The BOP `camera.json` layout.
    pub fn to_json(&self) -> Value {
        incusreg_io::json!({
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "width": self.width, "height": self.height,
        })
    }

    /// Write the BOP `camera.json` layout.
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<(), PnpError> {
        let path = path.as_ref();
        let text =
            serde_json::to_string_pretty(&self.to_json()).expect("a JSON object always serialises");
        std::fs::write(path, text + "\n").map_err(|source| PnpError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

fn to_size(x: f64, what: &str, err: &dyn Fn(String) -> PnpError) -> Result<u32, PnpError> {
    if x.is_finite() && x >= 1.0 && x.fract() == 0.0 && x <= u32::MAX as f64 {
        Ok(x as u32)
    } else {
        Err(err(format!(
            "the image {what} must be a positive integer, got {x:.3e}"
        )))
    }
}

/// A flat array of numbers, or `None` when any entry is not a number.
pub(crate) fn json_numbers(v: &Value) -> Option<Vec<f64>> {
    v.as_array()?.iter().map(|x| x.as_f64()).collect()
}

/// A 3×3 matrix given either as 9 numbers (row-major) or as 3 rows of 3.
pub(crate) fn json_matrix3(v: &Value) -> Option<Matrix3<f64>> {
    let arr = v.as_array()?;
    let flat: Vec<f64> = if arr.len() == 3 && arr.iter().all(|r| r.is_array()) {
        let rows: Option<Vec<Vec<f64>>> = arr.iter().map(json_numbers).collect();
        let rows = rows?;
        if rows.iter().any(|r| r.len() != 3) {
            return None;
        }
        rows.concat()
    } else {
        json_numbers(v)?
    };
    (flat.len() == 9).then(|| Matrix3::from_row_slice(&flat))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    /// A frame point u lands at u/f in the image resampled at 1/f (output pixel i covers input
    /// pixels [f i, f i + f)): the pixel centre (f i + f/2) of a block is the centre (i + ½) of its
    /// output pixel, for every point in front of the camera.
    #[test]
    fn a_downscaled_camera_projects_every_point_to_its_frame_position_over_the_factor() {
        let k = Intrinsics::microscope(1920, 1080);
        for f in [1u32, 2, 4, 7] {
            let d = k.downscaled(f, k.width.div_ceil(f), k.height.div_ceil(f));
            assert_eq!(
                (d.width, d.height),
                (1920u32.div_ceil(f), 1080u32.div_ceil(f))
            );
            for p in [
                Vector3::new(0.3, -0.2, 400.0),
                Vector3::new(-4.0, 2.5, 900.0),
            ] {
                let (a, b) = (k.project(&p).unwrap(), d.project(&p).unwrap());
                assert!(
                    (a.coords / f as f64 - b.coords).norm() < 1e-9,
                    "{a} / {f} vs {b}"
                );
            }
            let centre = k.unproject(&Point2::new(f as f64 * 3.5, f as f64 * 8.5));
            let back = d.project(&centre).unwrap();
            assert!((back.coords - Vector2::new(3.5, 8.5)).norm() < 1e-9);
        }
    }

    /// A camera file may state K twice (`fx`… beside `K`, the size twice) only if the two agree:
    /// the first layout won before, and `fx: 1000` beside the shared K of 50,000 px drew the
    /// ossicles 50× too small without a word.
    #[test]
    fn layouts_that_disagree_are_refused_naming_both() {
        let path = Path::new("cam.json");
        let k = "[[50000, 0, 960], [0, 50000, 540], [0, 0, 1]]";
        let read = |text: String| Intrinsics::from_json_str(&text, path);
        let agree = read(format!(
            r#"{{"fx": 50000, "fy": 50000, "cx": 960, "cy": 540, "K": {k}, "width": 1920, "height": 1080, "image_size_wh": [1920, 1080]}}"#
        ))
        .unwrap();
        assert_eq!(agree, Intrinsics::microscope(1920, 1080));
        let e = read(format!(
            r#"{{"fx": 1000, "fy": 1000, "cx": 960, "cy": 540, "K": {k}, "width": 1920, "height": 1080}}"#
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("cam.json: ")
                && e.contains("\"fx\", \"fy\", \"cx\", \"cy\" (fx 1000 fy 1000 cx 960 cy 540) and \"K\" (fx 50000")
                && e.ends_with("disagree: give one"),
            "{e}"
        );
        let e = read(format!(
            r#"{{"K": {k}, "image_size_wh": [1920, 1080], "width": 640, "height": 480}}"#
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("\"image_size_wh\" 1920×1080 and \"width\" / \"height\" 640×480 disagree"),
            "{e}"
        );
    }
}
