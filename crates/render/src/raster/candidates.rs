//! The first pass over a mesh's triangles for a window: the branch-free rejection of those whose
//! bounding box holds no pixel centre, or that face away on a closed surface, four at a time in
//! AVX2, so that the exact setup only sees triangles that mostly do cover something.

use super::float::{floor, hi, lo};
use super::scene::View;

/// Whether no pixel centre of the `w × h` window can lie in the window-coordinate bounding box
/// `[min_x, max_x] × [min_y, max_y]` (pixel i is a candidate when min ≤ i + 0.5 ≤ max).
/// Evaluated without branches: the outcome is random from one triangle to the next.
#[inline(always)]
fn no_pixel_centre(min_x: f64, max_x: f64, min_y: f64, max_y: f64, w: f64, h: f64) -> bool {
    !((max_x > 0.5) & (max_y > 0.5) & (min_x < w - 0.5) & (min_y < h - 0.5))
        | (floor((max_x - 0.5).min(w)) < min_x - 0.5)
        | (floor((max_y - 0.5).min(h)) < min_y - 0.5)
}

/// The triangles of `view`'s mesh that may cover a pixel centre of its window, in scene order,
/// into `out`: those in front of the near plane whose bounding box holds a pixel centre (the
/// cheap rejection of the many that do not, most of them in a crop), and those crossing it.
/// A first pass of its own, written without branches, so that the exact setup only sees
/// triangles that mostly do cover something.
///
/// `AVX`: built for AVX2, and called only where the CPU has it (four triangles at a time, the
/// same tests with the same IEEE operations, so the same triangles).
#[inline(always)]
pub(super) fn candidates<const AVX: bool>(view: &View<'_, '_>, out: &mut Vec<u32>) {
    let p = view.p;
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    out.clear();
    // Each triangle's index is written at the next free slot (at most its own) and kept by
    // advancing the slot when it passes.
    out.resize(p.triangles.len(), 0);
    #[cfg(target_arch = "x86_64")]
    let (start, mut k) = if AVX {
        // SAFETY: `AVX` is only set in the AVX2 build, run where the CPU has AVX2.
        unsafe { candidates_avx2(view, out) }
    } else {
        (0, 0)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let (start, mut k) = (0, 0);
    if p.bounds.is_empty() {
        for (i, tri) in p.triangles.iter().enumerate().skip(start) {
            out[k] = i as u32;
            k += is_candidate(view, tri, view.cull_local(i)) as usize;
        }
    } else {
        // The bounds are the same min / max of the corners before the window offset; adding it
        // is monotone, so `bound + offset` is exactly the min / max of the offset corners.
        let (ox, oy) = (view.ox, view.oy);
        for (i, b) in p.bounds.iter().enumerate().skip(start) {
            let reject = no_pixel_centre(b[0] + ox, b[2] + ox, b[1] + oy, b[3] + oy, w, h);
            out[k] = i as u32;
            k += !reject as usize;
        }
    }
    out.truncate(k);
}

/// [`candidates`] of the first multiple of four triangles, four per 256-bit register: writes
/// them to `out` (as long as the triangles) and returns how many triangles it
/// did and how many candidates it found. Every test is the scalar one, lane by lane, with the
/// same IEEE operations in the same order: `min_pd(a, b)` / `max_pd(a, b)` select as [`lo`] /
/// [`hi`] do (the second operand when unordered), `min_pd(x, w)` as `x.min(w)` for a non-NaN
/// `w`, the compares are the ordered (false on NaN) ones, and `floor_pd` equals [`floor`] on
/// every value that decides anything (below 2⁵¹; larger ones are clamped to the window first).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2")]
fn candidates_avx2(view: &View<'_, '_>, out: &mut [u32]) -> (usize, usize) {
    use std::arch::x86_64::*;
    let p = view.p;
    let n = p.triangles.len() / 4 * 4;
    assert!(out.len() >= n);
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    let half = _mm256_set1_pd(0.5);
    let (vw, vh) = (_mm256_set1_pd(w), _mm256_set1_pd(h));
    let (wl, hl) = (_mm256_set1_pd(w - 0.5), _mm256_set1_pd(h - 0.5));
    let (ox, oy) = (_mm256_set1_pd(view.ox), _mm256_set1_pd(view.oy));
    let zero = _mm256_setzero_pd();
    // Whether no pixel centre lies in the boxes: `no_pixel_centre`, lane by lane.
    let outside = |min_x: __m256d, max_x: __m256d, min_y: __m256d, max_y: __m256d| {
        let inside = _mm256_and_pd(
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(max_x, half),
                _mm256_cmp_pd::<_CMP_GT_OQ>(max_y, half),
            ),
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_LT_OQ>(min_x, wl),
                _mm256_cmp_pd::<_CMP_LT_OQ>(min_y, hl),
            ),
        );
        let gap_x = _mm256_cmp_pd::<_CMP_LT_OQ>(
            _mm256_floor_pd(_mm256_min_pd(_mm256_sub_pd(max_x, half), vw)),
            _mm256_sub_pd(min_x, half),
        );
        let gap_y = _mm256_cmp_pd::<_CMP_LT_OQ>(
            _mm256_floor_pd(_mm256_min_pd(_mm256_sub_pd(max_y, half), vh)),
            _mm256_sub_pd(min_y, half),
        );
        _mm256_or_pd(
            _mm256_andnot_pd(inside, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))),
            _mm256_or_pd(gap_x, gap_y),
        )
    };
    let mut k = 0;
    let mut emit = |t: usize, keep: __m256d| {
        let m = _mm256_movemask_pd(keep) as usize;
        for lane in 0..4 {
            out[k] = (t + lane) as u32;
            k += (m >> lane) & 1;
        }
    };
    if p.bounds.is_empty() {
        let proj = p.proj.as_ptr() as *const f64;
        let tris = p.triangles.as_ptr() as *const i32;
        let (cull, sign) = match &p.cull {
            Some((w, sign)) => (Some(w), *sign),
            None => (None, 0.0),
        };
        let sign = _mm256_set1_pd(sign);
        for t in (0..n).step_by(4) {
            // SAFETY: triangles t .. t + 4 exist (t + 4 ≤ n) and their vertex indices were
            // checked against the vertex count, so every gathered `proj` element exists.
            let corner = |c: i32| unsafe {
                let v = _mm_i32gather_epi32::<4>(
                    tris.add(3 * t),
                    _mm_setr_epi32(c, 3 + c, 6 + c, 9 + c),
                );
                let v = _mm256_cvtepu32_epi64(v);
                let i = _mm256_add_epi64(_mm256_add_epi64(v, v), v);
                [
                    _mm256_add_pd(_mm256_i64gather_pd::<8>(proj, i), ox),
                    _mm256_add_pd(_mm256_i64gather_pd::<8>(proj.add(1), i), oy),
                    _mm256_i64gather_pd::<8>(proj.add(2), i),
                ]
            };
            let sc = [corner(0), corner(1), corner(2)];
            let pos = |c: usize| _mm256_cmp_pd::<_CMP_GT_OQ>(sc[c][2], zero);
            let front = _mm256_and_pd(_mm256_and_pd(pos(0), pos(1)), pos(2));
            let any = _mm256_or_pd(_mm256_or_pd(pos(0), pos(1)), pos(2));
            let reject = outside(
                _mm256_min_pd(_mm256_min_pd(sc[0][0], sc[1][0]), sc[2][0]),
                _mm256_max_pd(_mm256_max_pd(sc[0][0], sc[1][0]), sc[2][0]),
                _mm256_min_pd(_mm256_min_pd(sc[0][1], sc[1][1]), sc[2][1]),
                _mm256_max_pd(_mm256_max_pd(sc[0][1], sc[1][1]), sc[2][1]),
            );
            let area = _mm256_sub_pd(
                _mm256_mul_pd(
                    _mm256_sub_pd(sc[1][0], sc[0][0]),
                    _mm256_sub_pd(sc[2][1], sc[0][1]),
                ),
                _mm256_mul_pd(
                    _mm256_sub_pd(sc[1][1], sc[0][1]),
                    _mm256_sub_pd(sc[2][0], sc[0][0]),
                ),
            );
            let c = match cull {
                Some(w) => {
                    let b = i32::from_le_bytes([
                        w[t] as u8,
                        w[t + 1] as u8,
                        w[t + 2] as u8,
                        w[t + 3] as u8,
                    ]);
                    _mm256_mul_pd(
                        _mm256_cvtepi32_pd(_mm_cvtepi8_epi32(_mm_cvtsi32_si128(b))),
                        sign,
                    )
                }
                None => zero,
            };
            let back = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_mul_pd(area, c), zero);
            let keep = _mm256_or_pd(
                _mm256_andnot_pd(_mm256_or_pd(reject, back), front),
                _mm256_andnot_pd(front, any),
            );
            emit(t, keep);
        }
    } else {
        let b = p.bounds.as_ptr() as *const f64;
        for t in (0..n).step_by(4) {
            // SAFETY: the bounds of triangles t .. t + 4 exist (t + 4 ≤ n).
            let r = unsafe {
                [
                    _mm256_loadu_pd(b.add(4 * t)),
                    _mm256_loadu_pd(b.add(4 * t + 4)),
                    _mm256_loadu_pd(b.add(4 * t + 8)),
                    _mm256_loadu_pd(b.add(4 * t + 12)),
                ]
            };
            // Transpose the four [min u, min v, max u, max v] rows.
            let (t0, t1) = (
                _mm256_unpacklo_pd(r[0], r[1]),
                _mm256_unpackhi_pd(r[0], r[1]),
            );
            let (t2, t3) = (
                _mm256_unpacklo_pd(r[2], r[3]),
                _mm256_unpackhi_pd(r[2], r[3]),
            );
            let reject = outside(
                _mm256_add_pd(_mm256_permute2f128_pd::<0x20>(t0, t2), ox),
                _mm256_add_pd(_mm256_permute2f128_pd::<0x31>(t0, t2), ox),
                _mm256_add_pd(_mm256_permute2f128_pd::<0x20>(t1, t3), oy),
                _mm256_add_pd(_mm256_permute2f128_pd::<0x31>(t1, t3), oy),
            );
            emit(
                t,
                _mm256_andnot_pd(reject, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))),
            );
        }
    }
    (n, k)
}

/// Whether triangle `tri` is a candidate of [`candidates`], from the vertices.
#[inline(always)]
pub(super) fn is_candidate(view: &View<'_, '_>, tri: &[u32; 3], cull: f64) -> bool {
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    let sc = [
        view.screen(tri[0]),
        view.screen(tri[1]),
        view.screen(tri[2]),
    ];
    // q = 1/z > 0 marks a vertex in front of the near plane (see `Posed::new`).
    let front = (sc[0][2] > 0.0) & (sc[1][2] > 0.0) & (sc[2][2] > 0.0);
    let any = (sc[0][2] > 0.0) | (sc[1][2] > 0.0) | (sc[2][2] > 0.0);
    let reject = no_pixel_centre(
        lo(lo(sc[0][0], sc[1][0]), sc[2][0]),
        hi(hi(sc[0][0], sc[1][0]), sc[2][0]),
        lo(lo(sc[0][1], sc[1][1]), sc[2][1]),
        hi(hi(sc[0][1], sc[1][1]), sc[2][1]),
        w,
        h,
    );
    // The back-face test of `setup_piece`, on the same window coordinates in the same order of
    // operations, so that both decide alike.
    let area = (sc[1][0] - sc[0][0]) * (sc[2][1] - sc[0][1])
        - (sc[1][1] - sc[0][1]) * (sc[2][0] - sc[0][0]);
    let back = area * cull > 0.0;
    (front & !reject & !back) | (!front & any)
}
