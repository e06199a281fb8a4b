//! Branch-free four-column coverage and z-test kernels for setups at most four columns wide:
//! SSE2 (the x86-64 baseline), AVX and a portable one, bit-identical to the scalar span path.

use super::setup::Setup;

/// [`rasterize_setup`] for a setup at most four columns wide: every row tests the four columns
/// `xs .. xs + 4` (starting at most four before the row's end, so that they lie in the row),
/// masked to the setup's columns, each centre exactly, and z-tests them, all without branches
/// (the trip counts and which pixels win are random from one tiny triangle to the next). The
/// covered columns are exactly those [`Setup::span`] would return (see there). The products
/// `a·x` and `qx·x` do not depend on the row and are formed once: `a·x + row` rounds the same
/// product as the scalar path does. SSE2 (part of the x86-64 baseline) evaluates two columns per
/// instruction with the same IEEE operations in the same order as the scalar version, so both
/// give bit-identical results.
///
/// [`rasterize_setup`]: super::coverage::rasterize_setup
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) fn rasterize_narrow(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    use std::arch::x86_64::*;
    let Some((xs, y0, y1)) = narrow_rows(s, b0, b1, w, hit, depth) else {
        return false;
    };
    // SAFETY: SSE2 is always available on x86-64; the loads and stores are of four elements
    // inside `hit` / `depth` (checked by `narrow_rows`), unaligned.
    unsafe {
        let x = xs as f64 + 0.5;
        let px = [_mm_set_pd(x + 1.0, x), _mm_set_pd(x + 3.0, x + 2.0)];
        let zero = _mm_setzero_pd();
        let ax = s.edges.map(|e| {
            let a = _mm_set1_pd(e.a);
            [_mm_mul_pd(a, px[0]), _mm_mul_pd(a, px[1])]
        });
        let ties = s
            .edges
            .map(|e| _mm_castsi128_pd(_mm_set1_epi32(-(e.owns_ties as i32))));
        let qx = _mm_set1_pd(s.qx);
        let qxpx = [_mm_mul_pd(qx, px[0]), _mm_mul_pd(qx, px[1])];
        let in_cols = narrow_columns(s, xs);
        let id = _mm_set1_epi32((si + 1) as i32);
        let mut won = _mm_setzero_ps();
        for y in y0..=y1 {
            let py = y as f64 + 0.5;
            let mut inside = [_mm_castsi128_pd(_mm_set1_epi32(-1)); 2];
            for e in 0..3 {
                let r = _mm_set1_pd(s.edges[e].row(py));
                for half in 0..2 {
                    let v = _mm_add_pd(ax[e][half], r);
                    let ok = _mm_or_pd(
                        _mm_cmpgt_pd(v, zero),
                        _mm_and_pd(_mm_cmpeq_pd(v, zero), ties[e]),
                    );
                    inside[half] = _mm_and_pd(inside[half], ok);
                }
            }
            let qrow = _mm_set1_pd(s.q0 + s.qy * py);
            // `cvtpd2ps` rounds to nearest like `as f32`; the low halves hold the two values.
            let q = _mm_movelh_ps(
                _mm_cvtpd_ps(_mm_add_pd(qrow, qxpx[0])),
                _mm_cvtpd_ps(_mm_add_pd(qrow, qxpx[1])),
            );
            // 64-bit lane masks to 32-bit ones (both halves of each are equal: take the low
            // ones), cleared outside the setup's columns.
            let inside = _mm_and_ps(
                in_cols,
                _mm_shuffle_ps::<0b10_00_10_00>(_mm_castpd_ps(inside[0]), _mm_castpd_ps(inside[1])),
            );
            let at = (y - b0) as usize * w + xs as usize;
            won = _mm_or_ps(won, z_test_four(depth, hit, at, inside, q, id));
        }
        _mm_movemask_ps(won) != 0
    }
}

/// The first column and the rows of a narrow setup in band `b0 ..= b1` (`None` when it has no
/// row there), with the bounds the unchecked four-pixel accesses rely on checked once: every row's
/// four pixels, columns `xs .. xs + 4 ≤ w`, lie in `hit` and `depth`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn narrow_rows(
    s: &Setup,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &[u32],
    depth: &[f32],
) -> Option<(i32, i32, i32)> {
    let xs = s.x0.min(w as i32 - 4);
    let (y0, y1) = (s.y0.max(b0), s.y1.min(b1));
    if y0 > y1 {
        return None;
    }
    let last = (y1 - b0) as usize * w + xs as usize + 4;
    assert!(xs >= 0 && xs as usize + 4 <= w && last <= hit.len() && last <= depth.len());
    Some((xs, y0, y1))
}

/// The 32-bit lane mask of the columns `xs .. xs + 4` that lie in the setup's `x0 ..= x1`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn narrow_columns(s: &Setup, xs: i32) -> std::arch::x86_64::__m128 {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is always available on x86-64.
    unsafe {
        let cols = _mm_add_epi32(_mm_set1_epi32(xs), _mm_set_epi32(3, 2, 1, 0));
        _mm_castsi128_ps(_mm_andnot_si128(
            _mm_or_si128(
                _mm_cmplt_epi32(cols, _mm_set1_epi32(s.x0)),
                _mm_cmpgt_epi32(cols, _mm_set1_epi32(s.x1)),
            ),
            _mm_set1_epi32(-1),
        ))
    }
}

/// The branch-free z-test of four pixels at `at`: where `inside` and `q` is nearer than the
/// stored depth, store `q` and the triangle's `id`; returns the lanes that won.
///
/// # Safety
/// `at + 4` must not exceed `depth.len()` nor `hit.len()` (see [`narrow_rows`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn z_test_four(
    depth: &mut [f32],
    hit: &mut [u32],
    at: usize,
    inside: std::arch::x86_64::__m128,
    q: std::arch::x86_64::__m128,
    id: std::arch::x86_64::__m128i,
) -> std::arch::x86_64::__m128 {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is always available on x86-64; four elements inside `hit` / `depth` (the
    // caller's contract), unaligned.
    unsafe {
        let dp = depth.as_mut_ptr().add(at);
        let hp = hit.as_mut_ptr().add(at) as *mut __m128i;
        let d = _mm_loadu_ps(dp);
        let closer = _mm_and_ps(inside, _mm_cmpgt_ps(q, d));
        _mm_storeu_ps(
            dp,
            _mm_or_ps(_mm_and_ps(closer, q), _mm_andnot_ps(closer, d)),
        );
        let c = _mm_castps_si128(closer);
        let h = _mm_loadu_si128(hp);
        _mm_storeu_si128(
            hp,
            _mm_or_si128(_mm_and_si128(c, id), _mm_andnot_si128(c, h)),
        );
        closer
    }
}

/// [`rasterize_narrow`] with AVX: the four columns in one 256-bit register, the same IEEE
/// operations in the same order (the ordered, quiet `>` and `==` compares decide as SSE2's), so
/// bit-identical results.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
pub(super) fn rasterize_narrow_avx(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    use std::arch::x86_64::*;
    let Some((xs, y0, y1)) = narrow_rows(s, b0, b1, w, hit, depth) else {
        return false;
    };
    let x = xs as f64 + 0.5;
    let px = _mm256_set_pd(x + 3.0, x + 2.0, x + 1.0, x);
    let zero = _mm256_setzero_pd();
    let ax = s.edges.map(|e| _mm256_mul_pd(_mm256_set1_pd(e.a), px));
    let ties = s
        .edges
        .map(|e| _mm256_castsi256_pd(_mm256_set1_epi64x(-(e.owns_ties as i64))));
    let qxpx = _mm256_mul_pd(_mm256_set1_pd(s.qx), px);
    let in_cols = narrow_columns(s, xs);
    let id = _mm_set1_epi32((si + 1) as i32);
    let mut won = _mm_setzero_ps();
    for y in y0..=y1 {
        let py = y as f64 + 0.5;
        let mut inside = _mm256_castsi256_pd(_mm256_set1_epi32(-1));
        for e in 0..3 {
            let v = _mm256_add_pd(ax[e], _mm256_set1_pd(s.edges[e].row(py)));
            let ok = _mm256_or_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(v, zero),
                _mm256_and_pd(_mm256_cmp_pd::<_CMP_EQ_OQ>(v, zero), ties[e]),
            );
            inside = _mm256_and_pd(inside, ok);
        }
        // Rounds to nearest like `as f32`.
        let q = _mm256_cvtpd_ps(_mm256_add_pd(_mm256_set1_pd(s.q0 + s.qy * py), qxpx));
        let inside = _mm_and_ps(
            in_cols,
            _mm_shuffle_ps::<0b10_00_10_00>(
                _mm_castpd_ps(_mm256_castpd256_pd128(inside)),
                _mm_castpd_ps(_mm256_extractf128_pd::<1>(inside)),
            ),
        );
        let at = (y - b0) as usize * w + xs as usize;
        // SAFETY: the four pixels at `at` lie in `hit` / `depth` (checked by `narrow_rows`).
        won = _mm_or_ps(won, unsafe { z_test_four(depth, hit, at, inside, q, id) });
    }
    _mm_movemask_ps(won) != 0
}

/// [`rasterize_narrow`] on other targets.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
pub(super) fn rasterize_narrow(
    s: &Setup,
    si: u32,
    b0: i32,
    b1: i32,
    w: usize,
    hit: &mut [u32],
    depth: &mut [f32],
) -> bool {
    let xs = s.x0.min(w as i32 - 4);
    let mut won = false;
    for y in s.y0.max(b0)..=s.y1.min(b1) {
        let py = y as f64 + 0.5;
        let r = [s.edges[0].row(py), s.edges[1].row(py), s.edges[2].row(py)];
        let qrow = s.q0 + s.qy * py;
        let base = (y - b0) as usize * w;
        for x in xs..xs + 4 {
            let px = x as f64 + 0.5;
            let inside = (x >= s.x0)
                & (x <= s.x1)
                & s.edges[0].inside_nb(px, r[0])
                & s.edges[1].inside_nb(px, r[1])
                & s.edges[2].inside_nb(px, r[2]);
            let q = (qrow + s.qx * px) as f32;
            let i = base + x as usize;
            let closer = inside & (q > depth[i]);
            depth[i] = std::hint::select_unpredictable(closer, q, depth[i]);
            hit[i] = std::hint::select_unpredictable(closer, si + 1, hit[i]);
            won |= closer;
        }
    }
    won
}
