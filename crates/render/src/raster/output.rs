//! What a render returns: per-pixel hits, depth, barycentrics and attributes over the window.

use super::Roi;

/// The surface seen at one pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index of the mesh in the scene.
    pub mesh: usize,
    /// Index of the triangle in that mesh.
    pub face: usize,
}

/// The result of [`render`]: per-pixel arrays over the window, row-major (`index = row · width +
/// column`, relative to the window's top-left pixel).
///
/// [`render`]: crate::render
#[derive(Debug, Clone)]
pub struct Render {
    pub(super) roi: Roi,
    pub(super) channels: usize,
    /// First global triangle index of each mesh, plus the total.
    pub(super) offsets: Vec<u32>,
    /// 0 for background, else 1 + the global index of the visible triangle.
    pub(super) hit: Vec<u32>,
    pub(super) depth: Vec<f32>,
    pub(super) barycentric: Vec<[f32; 3]>,
    pub(super) attributes: Vec<f32>,
    /// Inclusive window rectangle `[x0, y0, x1, y1]` outside which every pixel is background.
    pub(super) dirty: Option<[i32; 4]>,
}

impl Render {
    pub(super) fn empty(roi: Roi, channels: usize, barycentric: bool) -> Render {
        let n = roi.len();
        Render {
            roi,
            channels,
            offsets: vec![0],
            hit: vec![0; n],
            depth: vec![0.0; n],
            barycentric: if barycentric {
                vec![[0.0; 3]; n]
            } else {
                Vec::new()
            },
            attributes: vec![f32::NAN; n * channels],
            dirty: None,
        }
    }

    /// The window of the full image these arrays cover.
    pub fn roi(&self) -> Roi {
        self.roi
    }

    pub fn width(&self) -> u32 {
        self.roi.width
    }

    pub fn height(&self) -> u32 {
        self.roi.height
    }

    /// Number of attribute channels (0 when no mesh had attributes or they were not requested).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The surface at window pixel `index`, `None` for background.
    #[inline]
    pub fn hit(&self, index: usize) -> Option<Hit> {
        let h = self.hit[index];
        (h != 0).then(|| self.split(h - 1))
    }

    /// The surface at window column `x`, row `y`.
    pub fn hit_at(&self, x: u32, y: u32) -> Option<Hit> {
        self.hit(y as usize * self.roi.width as usize + x as usize)
    }

    #[inline]
    pub fn is_covered(&self, index: usize) -> bool {
        self.hit[index] != 0
    }

    #[inline]
    fn split(&self, global: u32) -> Hit {
        let mesh = self.offsets.partition_point(|&o| o <= global) - 1;
        Hit {
            mesh,
            face: (global - self.offsets[mesh]) as usize,
        }
    }

    /// Coverage mask.
    pub fn mask(&self) -> Vec<bool> {
        self.hit.iter().map(|&h| h != 0).collect()
    }

    /// Number of covered pixels.
    pub fn covered(&self) -> usize {
        self.hit.iter().filter(|&&h| h != 0).count()
    }

    /// Covered pixels per mesh.
    pub fn pixels_per_mesh(&self) -> Vec<usize> {
        let mut counts = vec![0; self.offsets.len() - 1];
        for &h in &self.hit {
            if h != 0 {
                counts[self.split(h - 1).mesh] += 1;
            }
        }
        counts
    }

    /// Mesh index per pixel, −1 for background.
    pub fn mesh_ids(&self) -> Vec<i32> {
        self.ids(|h| h.mesh as i32)
    }

    /// Triangle index (within its mesh) per pixel, −1 for background.
    pub fn face_ids(&self) -> Vec<i32> {
        self.ids(|h| h.face as i32)
    }

    fn ids(&self, f: impl Fn(Hit) -> i32) -> Vec<i32> {
        // Neighbouring pixels mostly show the same mesh: remember its range of global ids.
        let (mut lo, mut hi, mut mesh) = (0u32, 0u32, 0usize);
        self.hit
            .iter()
            .map(|&h| {
                if h == 0 {
                    return -1;
                }
                let g = h - 1;
                if g < lo || g >= hi {
                    mesh = self.split(g).mesh;
                    (lo, hi) = (self.offsets[mesh], self.offsets[mesh + 1]);
                }
                f(Hit {
                    mesh,
                    face: (g - lo) as usize,
                })
            })
            .collect()
    }

    /// Take the depth, barycentric and attribute buffers out (as [`Render::depth`],
    /// [`Render::barycentric`] and [`Render::attributes`] lay them out) without copying.
    pub fn into_buffers(self) -> (Vec<f32>, Vec<[f32; 3]>, Vec<f32>) {
        (self.depth, self.barycentric, self.attributes)
    }

    /// Camera-frame z of the visible surface (mm), 0 for background.
    pub fn depth(&self) -> &[f32] {
        &self.depth
    }

    /// Perspective-correct barycentric coordinates of the visible point in its triangle (weights of
    /// the triangle's corners in file order), zeros for background; empty unless requested.
    pub fn barycentric(&self) -> &[[f32; 3]] {
        &self.barycentric
    }

    /// Interpolated attributes, [`Render::channels`] per pixel, NaN for background and for meshes
    /// without attributes; empty unless requested.
    pub fn attributes(&self) -> &[f32] {
        &self.attributes
    }
}
