//! What a caller gives the rasterizer: the window, the meshes with their poses and optional
//! per-vertex attributes, and which outputs to compute.

use incusreg_mesh::Mesh;
use incusreg_pnp::Pose;

use crate::RenderError;

/// A rectangle of pixels of the full image: columns `x .. x + width`, rows `y .. y + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl Roi {
    pub fn new(x: u32, y: u32, width: u32, height: u32) -> Roi {
        Roi {
            x,
            y,
            width,
            height,
        }
    }

    /// The whole image.
    pub fn full(width: u32, height: u32) -> Roi {
        Roi::new(0, 0, width, height)
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Check that the window is non-empty and lies inside a `image_width × image_height` image.
    pub fn check_inside(&self, image_width: u32, image_height: u32) -> Result<(), RenderError> {
        if self.width == 0 || self.height == 0 {
            return Err(RenderError::EmptyRoi {
                width: self.width,
                height: self.height,
            });
        }
        let right = self.x as u64 + self.width as u64;
        let bottom = self.y as u64 + self.height as u64;
        if right > image_width as u64 || bottom > image_height as u64 {
            return Err(RenderError::RoiOutside {
                x: self.x,
                y: self.y,
                width: self.width,
                height: self.height,
                image_width,
                image_height,
            });
        }
        Ok(())
    }
}

/// Per-vertex attribute values of one mesh: `channels` values per vertex, vertex-major.
#[derive(Debug, Clone, Copy)]
pub enum AttributeValues<'a> {
    F32(&'a [f32]),
    F64(&'a [f64]),
}

/// Per-vertex attributes (any number of channels, f32 or f64) to interpolate over the surface.
/// NaN values are allowed and propagate to the pixels whose triangle uses them.
#[derive(Debug, Clone, Copy)]
pub struct Attributes<'a> {
    pub values: AttributeValues<'a>,
    pub channels: usize,
}

impl<'a> Attributes<'a> {
    pub fn f64(values: &'a [f64], channels: usize) -> Self {
        Attributes {
            values: AttributeValues::F64(values),
            channels,
        }
    }

    pub fn f32(values: &'a [f32], channels: usize) -> Self {
        Attributes {
            values: AttributeValues::F32(values),
            channels,
        }
    }

    pub(super) fn len(&self) -> usize {
        match self.values {
            AttributeValues::F32(v) => v.len(),
            AttributeValues::F64(v) => v.len(),
        }
    }

    pub(super) fn to_f64(self) -> Vec<f64> {
        match self.values {
            AttributeValues::F32(v) => v.iter().map(|&x| x as f64).collect(),
            AttributeValues::F64(v) => v.to_vec(),
        }
    }
}

/// One mesh of a scene: geometry in its own (object / CT) frame, its camera-from-object pose and
/// optional per-vertex attributes.
#[derive(Debug, Clone, Copy)]
pub struct SceneMesh<'a> {
    pub vertices: &'a [[f64; 3]],
    pub triangles: &'a [[u32; 3]],
    pub pose: Pose,
    pub attributes: Option<Attributes<'a>>,
}

impl<'a> SceneMesh<'a> {
    pub fn new(mesh: &'a Mesh, pose: Pose) -> Self {
        SceneMesh {
            vertices: &mesh.vertices,
            triangles: &mesh.triangles,
            pose,
            attributes: None,
        }
    }

    pub fn with_attributes(mut self, attributes: Attributes<'a>) -> Self {
        self.attributes = Some(attributes);
        self
    }
}

/// Which per-pixel outputs beyond coverage, ids and depth to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderOptions {
    pub barycentric: bool,
    pub attributes: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            barycentric: true,
            attributes: true,
        }
    }
}

impl RenderOptions {
    /// Coverage, mesh / triangle ids and depth only.
    pub fn visibility() -> Self {
        RenderOptions {
            barycentric: false,
            attributes: false,
        }
    }
}
