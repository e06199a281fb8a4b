//! Coordinate-map images: the (μ, ν) latitude / longitude of a mapped mesh as the camera sees it
//! (the paper's "GT colour mask", the regression target of the UNet).
//!
//! The map is given per vertex; a vertex outside the map has NaN. A triangle with any undefined
//! corner is not part of the map: it still occludes (it is rendered), but its pixels are masked
//! out. Other meshes of the scene occlude the mapped one and are masked out too.
//!
//! ## Encodings
//!
//! - **16-bit PNG** ([`CoordMapImage::save_png16`]), lossless up to the 16-bit quantisation: an RGB
//!   image with 16 bits per channel; inside the mask `R = round(μ · 65535)`,
//!   `G = round(ν · 65535)`, `B = 65535`; outside the mask `R = G = B = 0`. Decode with
//!   `mask = B == 65535`, `μ = R / 65535`, `ν = G / 65535` (error ≤ 7.7·10⁻⁶).
//! - **`.npy`** ([`CoordMapImage::save_npy`]): float32, shape `(height, width, 3)`, channels
//!   `μ, ν, mask` with mask 1.0 inside and 0.0 outside, and μ = ν = NaN outside.
//! - **8-bit preview** ([`CoordMapImage::preview`]): RGB, `R = round(μ · 255)`, `G = round(ν · 255)`,
//!   `B = 0` inside the mask, black outside: latitude in red and longitude in green, as in the
//!   paper's figures.

use std::path::Path;

use image::{ImageBuffer, Rgb, RgbImage};
use incusreg_pnp::Intrinsics;

use crate::{Attributes, RenderError, RenderOptions, Roi, SceneMesh, npy, render};

/// Value of the 16-bit PNG's blue channel inside the mask.
pub const MASK16: u16 = u16::MAX;

/// A rendered (μ, ν) map over a window of the image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct CoordMapImage {
    pub roi: Roi,
    /// Latitude μ ∈ [0, 1] inside the mask, NaN outside.
    pub mu: Vec<f32>,
    /// Longitude ν ∈ [0, 1] inside the mask, NaN outside.
    pub nu: Vec<f32>,
    pub mask: Vec<bool>,
}

/// Render the coordinate map of `meshes[mapped]` (per-vertex `latitude`, `longitude`, NaN where
/// undefined, otherwise in [0, 1]); the other meshes only occlude.
pub fn render_coordinate_map(
    meshes: &[SceneMesh<'_>],
    mapped: usize,
    latitude: &[f64],
    longitude: &[f64],
    camera: &Intrinsics,
    roi: Option<Roi>,
) -> Result<CoordMapImage, RenderError> {
    let Some(target) = meshes.get(mapped) else {
        return Err(RenderError::InvalidInput(format!(
            "the mapped mesh {mapped} is not in a scene of {} meshes",
            meshes.len()
        )));
    };
    let n = target.vertices.len();
    for (name, values) in [("latitude", latitude), ("longitude", longitude)] {
        if values.len() != n {
            return Err(RenderError::InvalidInput(format!(
                "the map has {} {name} values for a mesh of {n} vertices",
                values.len()
            )));
        }
        if let Some(i) = values
            .iter()
            .position(|v| !v.is_nan() && !(0.0..=1.0).contains(v))
        {
            return Err(RenderError::InvalidInput(format!(
                "{name} of vertex {i} is {}, outside [0, 1]",
                values[i]
            )));
        }
    }
    let interleaved: Vec<f64> = latitude
        .iter()
        .zip(longitude)
        .flat_map(|(&a, &b)| [a, b])
        .collect();
    let defined: Vec<bool> = target
        .triangles
        .iter()
        .map(|t| {
            t.iter()
                .all(|&v| latitude[v as usize].is_finite() && longitude[v as usize].is_finite())
        })
        .collect();
    let scene: Vec<SceneMesh<'_>> = meshes
        .iter()
        .enumerate()
        .map(|(i, m)| SceneMesh {
            attributes: (i == mapped).then(|| Attributes::f64(&interleaved, 2)),
            ..*m
        })
        .collect();
    let r = render(
        &scene,
        camera,
        roi,
        RenderOptions {
            barycentric: false,
            attributes: true,
        },
    )?;
    let len = r.roi().len();
    let attrs = r.attributes();
    let mut out = CoordMapImage {
        roi: r.roi(),
        mu: vec![f32::NAN; len],
        nu: vec![f32::NAN; len],
        mask: vec![false; len],
    };
    for i in 0..len {
        if let Some(h) = r.hit(i)
            && h.mesh == mapped
            && defined[h.face]
        {
            // Barycentric weights can be a rounding error below 0 on a triangle's edge.
            out.mu[i] = attrs[2 * i].clamp(0.0, 1.0);
            out.nu[i] = attrs[2 * i + 1].clamp(0.0, 1.0);
            out.mask[i] = true;
        }
    }
    Ok(out)
}

impl CoordMapImage {
    pub fn width(&self) -> u32 {
        self.roi.width
    }

    pub fn height(&self) -> u32 {
        self.roi.height
    }

    /// The lossless 16-bit RGB encoding described in the module documentation.
    pub fn to_rgb16(&self) -> ImageBuffer<Rgb<u16>, Vec<u16>> {
        let mut data = vec![0u16; self.mask.len() * 3];
        for (i, px) in data.chunks_exact_mut(3).enumerate() {
            if self.mask[i] {
                px[0] = quantise(self.mu[i], 65535.0) as u16;
                px[1] = quantise(self.nu[i], 65535.0) as u16;
                px[2] = MASK16;
            }
        }
        ImageBuffer::from_raw(self.width(), self.height(), data)
            .expect("the buffer has width × height × 3 values")
    }

    /// Decode the 16-bit encoding; errors when the image is not 16-bit RGB or uses a mask value
    /// other than 0 and 65535.
    pub fn from_rgb16(img: &ImageBuffer<Rgb<u16>, Vec<u16>>) -> Result<Self, RenderError> {
        let len = (img.width() * img.height()) as usize;
        let mut out = CoordMapImage {
            roi: Roi::full(img.width(), img.height()),
            mu: vec![f32::NAN; len],
            nu: vec![f32::NAN; len],
            mask: vec![false; len],
        };
        for (i, px) in img.pixels().enumerate() {
            match px.0[2] {
                MASK16 => {
                    out.mu[i] = px.0[0] as f32 / 65535.0;
                    out.nu[i] = px.0[1] as f32 / 65535.0;
                    out.mask[i] = true;
                }
                0 => {}
                other => {
                    return Err(RenderError::InvalidInput(format!(
                        "pixel {i} has mask value {other}; a coordinate-map PNG uses 0 or 65535"
                    )));
                }
            }
        }
        Ok(out)
    }

    /// The 8-bit preview: μ in red, ν in green, black outside the mask.
    pub fn preview(&self) -> RgbImage {
        let mut img = RgbImage::new(self.width(), self.height());
        for (i, px) in img.pixels_mut().enumerate() {
            if self.mask[i] {
                *px = Rgb([
                    quantise(self.mu[i], 255.0) as u8,
                    quantise(self.nu[i], 255.0) as u8,
                    0,
                ]);
            }
        }
        img
    }

    pub fn save_png16(&self, path: &Path) -> Result<(), RenderError> {
        self.to_rgb16().save(path).map_err(|e| image_error(path, e))
    }

    /// Read a 16-bit coordinate-map PNG written by [`CoordMapImage::save_png16`].
    pub fn read_png16(path: &Path) -> Result<Self, RenderError> {
        let img = image::open(path).map_err(|e| image_error(path, e))?;
        let image::DynamicImage::ImageRgb16(rgb) = img else {
            return Err(RenderError::Image {
                path: path.to_path_buf(),
                message: format!(
                    "not a 16-bit RGB coordinate-map PNG (colour type {:?})",
                    img.color()
                ),
            });
        };
        Self::from_rgb16(&rgb).map_err(|e| RenderError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    pub fn save_preview(&self, path: &Path) -> Result<(), RenderError> {
        self.preview().save(path).map_err(|e| image_error(path, e))
    }

    /// float32 `(height, width, 3)`: μ, ν (NaN outside), mask (1 / 0).
    pub fn save_npy(&self, path: &Path) -> Result<(), RenderError> {
        let mut data = Vec::with_capacity(self.mask.len() * 3);
        for i in 0..self.mask.len() {
            data.extend_from_slice(&[self.mu[i], self.nu[i], self.mask[i] as u8 as f32]);
        }
        npy::write_f32(
            path,
            &[self.height() as usize, self.width() as usize, 3],
            &data,
        )
    }
}

fn quantise(v: f32, scale: f32) -> f32 {
    (v.clamp(0.0, 1.0) * scale).round()
}

pub(crate) fn image_error(path: &Path, e: image::ImageError) -> RenderError {
    match e {
        image::ImageError::IoError(source) => RenderError::Io {
            path: path.to_path_buf(),
            source,
        },
        other => RenderError::Image {
            path: path.to_path_buf(),
            message: other.to_string(),
        },
    }
}
