//! Triangle setup: the pixel-centre bounding box in the window, the three edge functions
//! (Pineda 1988) oriented by the projected signed area with the top-left tie rule, the `1/z`
//! plane, and the Sutherland–Hodgman clip of triangles crossing the near plane.

use super::float::{ceil, floor};
use super::scene::View;
use super::{Roi, Z_NEAR};

/// Triangles at most this many columns wide test each column instead of estimating the span.
pub(super) const NARROW: f64 = 3.0;

/// One edge's function `a·x + (b·y + c)`, oriented positive inside, and whether a pixel centre
/// exactly on it belongs to this triangle (top-left rule).
#[derive(Debug, Clone, Copy)]
pub(super) struct Edge {
    pub(super) a: f64,
    /// `1/a` (∞ for a horizontal edge), for the span estimate.
    pub(super) inv_a: f64,
    pub(super) b: f64,
    pub(super) c: f64,
    pub(super) owns_ties: bool,
}

impl Edge {
    #[inline(always)]
    pub(super) fn row(&self, y: f64) -> f64 {
        self.b * y + self.c
    }

    #[inline(always)]
    pub(super) fn inside(&self, x: f64, row: f64) -> bool {
        let e = self.a * x + row;
        e > 0.0 || (e == 0.0 && self.owns_ties)
    }

    /// [`Edge::inside`] without short-circuit branches.
    #[cfg(not(target_arch = "x86_64"))]
    #[inline(always)]
    pub(super) fn inside_nb(&self, x: f64, row: f64) -> bool {
        let e = self.a * x + row;
        (e > 0.0) | ((e == 0.0) & self.owns_ties)
    }
}

/// A projected triangle (or a near-clipped piece of one) ready to rasterize.
#[derive(Debug, Clone, Copy)]
pub(super) struct Setup {
    /// Global triangle index.
    pub(super) id: u32,
    pub(super) mesh: u32,
    /// A piece of a triangle cut by the near plane: its corners are not the triangle's.
    pub(super) clipped: bool,
    pub(super) x0: i32,
    pub(super) x1: i32,
    pub(super) y0: i32,
    pub(super) y1: i32,
    pub(super) edges: [Edge; 3],
    /// `1/z = q0 + qx·x + qy·y` over the window.
    pub(super) q0: f64,
    pub(super) qx: f64,
    pub(super) qy: f64,
    /// `1/z` at the corners and twice the projected area, for perspective-correct barycentrics.
    pub(super) q: [f64; 3],
    pub(super) area: f64,
}

/// A projected corner: screen position, `1/z`, and a key that orders the corners shared between
/// triangles identically for both (the vertex index, or a unique key for clip points).
#[derive(Debug, Clone, Copy)]
pub(super) struct Corner {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) q: f64,
    pub(super) key: u64,
}

/// Set up candidate triangle `tri` for the window: `emit` receives its setup (or, for a triangle
/// crossing the near plane, those of its clipped pieces), unless it covers no pixel centre.
#[inline(always)]
pub(super) fn setup_triangle(
    view: &View<'_, '_>,
    tri: &[u32; 3],
    (id, mesh): (u32, u32),
    emit: &mut impl FnMut(Setup),
) {
    let in_front = [tri[0], tri[1], tri[2]].map(|v| view.p.proj[v as usize][2] > 0.0);
    if in_front.iter().all(|&f| f) {
        let c = [
            view.corner(tri[0]),
            view.corner(tri[1]),
            view.corner(tri[2]),
        ];
        if let Some(s) = setup_piece(c, (id, mesh, false), view.roi, view.cull(id)) {
            emit(s);
        }
    } else if in_front.iter().any(|&f| f) {
        setup_clipped(view, tri, in_front, (id, mesh), emit);
    }
}

/// The rare triangle crossing the near plane, kept out of the hot loop.
#[cold]
#[inline(never)]
pub(super) fn setup_clipped(
    view: &View<'_, '_>,
    tri: &[u32; 3],
    in_front: [bool; 3],
    (id, mesh): (u32, u32),
    emit: &mut impl FnMut(Setup),
) {
    let p = view.p;
    // Sutherland–Hodgman against z = Z_NEAR in camera space; the clip point of an edge is computed
    // from its lower-numbered vertex so that neighbours sharing the edge get the same point.
    let mut poly: Vec<Corner> = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (fa, fb) = (in_front[i], in_front[(i + 1) % 3]);
        if fa {
            poly.push(view.corner(a));
        }
        if fa != fb {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            let (pl, ph) = (p.cam[lo as usize], p.cam[hi as usize]);
            let s = (Z_NEAR - pl[2]) / (ph[2] - pl[2]);
            let c = [
                pl[0] + s * (ph[0] - pl[0]),
                pl[1] + s * (ph[1] - pl[1]),
                Z_NEAR,
            ];
            let q = 1.0 / Z_NEAR;
            poly.push(Corner {
                x: p.fx * c[0] * q + view.ox,
                y: p.fy * c[1] * q + view.oy,
                q,
                key: (1u64 << 63) | (((lo as u64) << 31) ^ hi as u64),
            });
        }
    }
    for k in 1..poly.len().saturating_sub(1) {
        if let Some(s) = setup_piece(
            [poly[0], poly[k], poly[k + 1]],
            (id, mesh, true),
            view.roi,
            0.0,
        ) {
            emit(s);
        }
    }
}

/// Set up one projected triangle: pixel-centre bounding box in the window, edge functions
/// oriented by the projected signed area, and the `1/z` plane. Triangles covering no pixel centre
/// of the window, and triangles seen exactly edge-on, are dropped.
#[inline(always)]
pub(super) fn setup_piece(
    c: [Corner; 3],
    (id, mesh, clipped): (u32, u32, bool),
    roi: Roi,
    cull: f64,
) -> Option<Setup> {
    let (w, h) = (roi.width as f64, roi.height as f64);
    let min_x = c[0].x.min(c[1].x).min(c[2].x);
    let max_x = c[0].x.max(c[1].x).max(c[2].x);
    let min_y = c[0].y.min(c[1].y).min(c[2].y);
    let max_y = c[0].y.max(c[1].y).max(c[2].y);
    // Pixel i is a candidate when its centre i + 0.5 lies in [min, max].
    let x0 = ceil((min_x - 0.5).max(-1.0));
    let x1 = floor((max_x - 0.5).min(w));
    let y0 = ceil((min_y - 0.5).max(-1.0));
    let y1 = floor((max_y - 0.5).min(h));
    let (x0, x1, y0, y1) = (x0.max(0.0), x1.min(w - 1.0), y0.max(0.0), y1.min(h - 1.0));
    // Written so that NaN also rejects.
    if !(x0 <= x1 && y0 <= y1) {
        return None;
    }
    let area = (c[1].x - c[0].x) * (c[2].y - c[0].y) - (c[1].y - c[0].y) * (c[2].x - c[0].x);
    // Facing away from the camera on a closed surface: never the nearest (`crate::facing`).
    if area == 0.0 || !area.is_finite() || area * cull > 0.0 {
        return None;
    }
    let sign = area.signum();
    let mut edges = [Edge {
        a: 0.0,
        inv_a: 0.0,
        b: 0.0,
        c: 0.0,
        owns_ties: false,
    }; 3];
    for (i, edge) in edges.iter_mut().enumerate() {
        // Edge i is opposite corner i, running from corner i+1 to corner i+2; its function is
        // positive towards corner i once multiplied by the area's sign.
        let (p, q) = (c[(i + 1) % 3], c[(i + 2) % 3]);
        // Which vertex number is lower is random: select the coordinates, do not branch.
        let swap = q.key < p.key;
        let pick = |x: f64, y: f64| std::hint::select_unpredictable(swap, x, y);
        let (lo_x, lo_y, hi_x, hi_y) = (
            pick(q.x, p.x),
            pick(q.y, p.y),
            pick(p.x, q.x),
            pick(p.y, q.y),
        );
        let s = pick(-sign, sign);
        let a = -(hi_y - lo_y);
        let b = hi_x - lo_x;
        let cc = -(a * lo_x) - b * lo_y;
        let (a, b, cc) = (s * a, s * b, s * cc);
        *edge = Edge {
            a,
            // Only wide triangles use the span estimate; narrow ones test every column.
            inv_a: if x1 - x0 > NARROW { 1.0 / a } else { 0.0 },
            b,
            c: cc,
            owns_ties: (a > 0.0) | ((a == 0.0) & (b > 0.0)),
        };
    }
    let inv = 1.0 / area.abs();
    let qx = (edges[1].a * (c[1].q - c[0].q) + edges[2].a * (c[2].q - c[0].q)) * inv;
    let qy = (edges[1].b * (c[1].q - c[0].q) + edges[2].b * (c[2].q - c[0].q)) * inv;
    Some(Setup {
        id,
        mesh,
        clipped,
        x0: x0 as i32,
        x1: x1 as i32,
        y0: y0 as i32,
        y1: y1 as i32,
        edges,
        q0: c[0].q - qx * c[0].x - qy * c[0].y,
        qx,
        qy,
        q: [c[0].q, c[1].q, c[2].q],
        area: area.abs(),
    })
}
