//! One band of rows and its slices of the output arrays: clearing a previous render's footprint
//! and the coverage pass over the band's triangles.

use super::coverage::rasterize_setup;
use super::setup::Setup;

/// One band of rows and its slices of the output arrays.
pub(super) struct Band<'a> {
    pub(super) y0: u32,
    pub(super) triangles: &'a [u32],
    pub(super) hit: &'a mut [u32],
    pub(super) depth: &'a mut [f32],
    pub(super) barycentric: &'a mut [[f32; 3]],
    pub(super) attributes: &'a mut [f32],
}

impl Band<'_> {
    /// Reset the band's part of the rectangle a previous render wrote to background.
    pub(super) fn clear(&mut self, stale: Option<[i32; 4]>, w: usize, channels: usize) {
        let Some([x0, y0, x1, y1]) = stale else {
            return;
        };
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        for y in y0.max(b0)..=y1.min(b1) {
            let r = (y - b0) as usize * w;
            let (a, b) = (r + x0 as usize, r + x1 as usize + 1);
            self.hit[a..b].fill(0);
            self.depth[a..b].fill(0.0);
            if !self.barycentric.is_empty() {
                self.barycentric[a..b].fill([0.0; 3]);
            }
            if channels > 0 {
                self.attributes[a * channels..b * channels].fill(f32::NAN);
            }
        }
    }

    /// Coverage and z-buffer; leaves `1 + setup index` in `hit` and `1/z` in `depth`.
    #[inline(always)]
    pub(super) fn rasterize(&mut self, setups: &[Setup], w: usize) {
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        for &si in self.triangles {
            rasterize_setup::<false>(&setups[si as usize], si, b0, b1, w, self.hit, self.depth);
        }
    }
}
