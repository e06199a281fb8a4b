//! Pass 2: each covered pixel's setup index replaced by its triangle id, and its depth,
//! perspective-correct barycentrics (Heckbert & Moreton 1991) and interpolated attributes; the
//! rare near-clipped piece intersects the pixel's ray with its triangle in camera space
//! (Möller & Trumbore 1997).

use incusreg_pnp::Intrinsics;

use super::Roi;
use super::band::Band;
use super::scene::Posed;
use super::setup::Setup;

pub(super) struct Resolve<'a> {
    pub(super) camera: &'a Intrinsics,
    pub(super) roi: Roi,
    pub(super) dirty: Option<[i32; 4]>,
    pub(super) offsets: &'a [u32],
    pub(super) meshes: &'a [Posed<'a>],
    pub(super) channels: usize,
}

impl Band<'_> {
    /// Replace setup indices by triangle ids and compute depth, barycentrics and attributes.
    #[inline(always)]
    pub(super) fn resolve(&mut self, setups: &[Setup], ctx: &Resolve<'_>, w: usize) {
        // Only the rectangle the triangles touched can hold anything.
        let Some([x0, y0, x1, y1]) = ctx.dirty else {
            return;
        };
        let rows = (self.hit.len() / w) as i32;
        let (b0, b1) = (self.y0 as i32, self.y0 as i32 + rows - 1);
        // Nested loops: the pixel's column and row without a division by the width.
        for (row, i0) in (y0.max(b0)..=y1.min(b1)).map(|y| (y, (y - b0) as usize * w)) {
            for col in x0..=x1 {
                let i = i0 + col as usize;
                self.resolve_pixel(setups, ctx, i, (col, row));
            }
        }
    }

    /// [`Band::resolve`] of window pixel `i`, at column `col`, row `row` of the window.
    #[inline(always)]
    fn resolve_pixel(
        &mut self,
        setups: &[Setup],
        ctx: &Resolve<'_>,
        i: usize,
        (col, row): (i32, i32),
    ) {
        let k = ctx.camera;
        let nc = ctx.channels;
        {
            let h = &mut self.hit[i];
            if *h == 0 {
                return;
            }
            let s = &setups[*h as usize - 1];
            *h = s.id + 1;
            let p = &ctx.meshes[s.mesh as usize];
            let tri = p.triangles[(s.id - ctx.offsets[s.mesh as usize]) as usize];
            let (x, y) = (col as f64 + 0.5, row as f64 + 0.5);
            let (l, z) = if s.clipped {
                // The piece's corners are not the triangle's: intersect the pixel's ray with the
                // triangle in camera space instead.
                let d = [
                    (ctx.roi.x as f64 + x - k.cx) / k.fx,
                    (ctx.roi.y as f64 + y - k.cy) / k.fy,
                    1.0,
                ];
                let [a, b, c] = tri.map(|v| &p.cam[v as usize]);
                // A ray grazing the plane (rounding): keep the z-buffer depth and the centroid.
                intersect(&d, a, b, c).unwrap_or(([1.0 / 3.0; 3], 1.0 / self.depth[i] as f64))
            } else {
                // Perspective-correct barycentrics from the screen-space ones β_i = G_i / |D|:
                // λ_i = β_i q_i / Σ β_j q_j with q = 1/z, and 1/z = Σ β_j q_j (Heckbert &
                // Moreton, "Interpolation for polygon texture mapping and shading", 1991).
                let g = s.edges.map(|e| e.a * x + e.row(y));
                let wq = [g[0] * s.q[0], g[1] * s.q[1], g[2] * s.q[2]];
                let sum = wq[0] + wq[1] + wq[2];
                let inv = 1.0 / sum;
                ([wq[0] * inv, wq[1] * inv, wq[2] * inv], s.area * inv)
            };
            self.depth[i] = z as f32;
            if !self.barycentric.is_empty() {
                self.barycentric[i] = [l[0] as f32, l[1] as f32, l[2] as f32];
            }
            if nc > 0
                && let Some(attr) = &p.attributes
            {
                let out = &mut self.attributes[i * nc..(i + 1) * nc];
                let [v0, v1, v2] = tri.map(|v| v as usize * nc);
                for (c, o) in out.iter_mut().enumerate() {
                    *o = (l[0] * attr[v0 + c] + l[1] * attr[v1 + c] + l[2] * attr[v2 + c]) as f32;
                }
            }
        }
    }
}

/// Intersect the ray `s·d` (camera centre at the origin, `d.z = 1`) with triangle `abc`: the
/// barycentric weights of `a, b, c` at the intersection and its camera z.
#[inline]
fn intersect(d: &[f64; 3], a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> Option<([f64; 3], f64)> {
    let e1 = sub(b, a);
    let e2 = sub(c, a);
    let pvec = cross(d, &e2);
    let det = dot(&e1, &pvec);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let tvec = [-a[0], -a[1], -a[2]];
    let l1 = dot(&tvec, &pvec) * inv;
    let qvec = cross(&tvec, &e1);
    let l2 = dot(d, &qvec) * inv;
    let s = dot(&e2, &qvec) * inv;
    Some(([1.0 - l1 - l2, l1, l2], s * d[2]))
}

#[inline(always)]
fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
