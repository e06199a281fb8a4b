//! Pass 1 for one setup: coverage and the z-buffer over the rows of a band. Wide triangles
//! bracket each row's covered span analytically and confirm its ends with the exact edge tests;
//! narrow ones take the four-column kernels of `narrow`.

use super::narrow::rasterize_narrow;
#[cfg(target_arch = "x86_64")]
use super::narrow::rasterize_narrow_avx;
use super::setup::{NARROW, Setup};

/// Rasterize setup `si` into the z-buffer of the rows `b0 ..= b1` (`hit` and `depth` hold those
/// rows, `w` pixels each): `hit` gets `1 + si` and `depth` the `1/z` where it is nearer. Returns
/// whether it won any pixel.
#[inline(always)]
pub(super) fn rasterize_setup<const AVX: bool>(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    // Four-column rows need a window at least four wide; narrower ones take the span path.
    if ((s.x1 - s.x0) as f64) <= NARROW && w >= 4 {
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: `AVX` is only set in the AVX2 build, run where the CPU has AVX2.
            return unsafe { rasterize_narrow_avx(s, si, b0, b1, w, hit, depth) };
        }
        return rasterize_narrow(s, si, b0, b1, w, hit, depth);
    }
    let mut won = false;
    for y in s.y0.max(b0)..=s.y1.min(b1) {
        let py = y as f64 + 0.5;
        let qrow = s.q0 + s.qy * py;
        let base = (y - b0) as usize * w;
        let Some((lo, hi)) = s.span(py) else { continue };
        let depth = &mut depth[base + lo as usize..=base + hi as usize];
        let hit = &mut hit[base + lo as usize..=base + hi as usize];
        let mut px = lo as f64 + 0.5;
        // Branch-free z-test: which layer wins is data-dependent, so a branch would be
        // mispredicted at every change of surface.
        for (d, h) in depth.iter_mut().zip(hit.iter_mut()) {
            let q = (qrow + s.qx * px) as f32;
            let closer = q > *d;
            *d = if closer { q } else { *d };
            *h = if closer { si + 1 } else { *h };
            px += 1.0;
        }
        // Whether this row won anything, for the fused path (dead code in the banded one).
        won |= hit.contains(&(si + 1));
    }
    won
}

impl Setup {
    /// The inclusive column range of this row (centre ordinate `py`) whose pixel centres pass all
    /// three edge tests, or `None`. Each edge test is monotone along the row (the rounded
    /// `a·x + row` is monotone in x), so the covered pixels form an interval; it is bracketed
    /// analytically and its ends confirmed with the exact per-pixel test, which therefore alone
    /// decides coverage.
    #[inline(always)]
    fn span(&self, py: f64) -> Option<(i32, i32)> {
        let rows = [
            self.edges[0].row(py),
            self.edges[1].row(py),
            self.edges[2].row(py),
        ];
        let inside = |x: i32| {
            let px = x as f64 + 0.5;
            self.edges.iter().zip(&rows).all(|(e, &r)| e.inside(px, r))
        };
        if ((self.x1 - self.x0) as f64) <= NARROW {
            let (mut lo, mut hi) = (self.x0, self.x1);
            while lo <= hi && !inside(lo) {
                lo += 1;
            }
            while hi >= lo && !inside(hi) {
                hi -= 1;
            }
            return (lo <= hi).then_some((lo, hi));
        }
        let (mut lo, mut hi) = (self.x0 as f64, self.x1 as f64);
        for (e, &r) in self.edges.iter().zip(&rows) {
            // Truncation toward zero is within one of floor / ceil; the margin of one more
            // column on each side is trimmed by the exact test below.
            if e.a > 0.0 {
                lo = lo.max((-r * e.inv_a - 0.5).clamp(-1e9, 1e9) as i32 as f64 - 1.0);
            } else if e.a < 0.0 {
                hi = hi.min((-r * e.inv_a - 0.5).clamp(-1e9, 1e9) as i32 as f64 + 1.0);
            } else if !(r > 0.0 || (r == 0.0 && e.owns_ties)) {
                return None;
            }
        }
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return None;
        }
        let (mut lo, mut hi) = (lo.max(self.x0 as f64) as i32, hi.min(self.x1 as f64) as i32);
        while lo <= hi && !inside(lo) {
            lo += 1;
        }
        while hi >= lo && !inside(hi) {
            hi -= 1;
        }
        (lo <= hi).then_some((lo, hi))
    }
}
