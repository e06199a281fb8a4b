//! Triangle setup of four triangles at a time, one per lane of 256-bit AVX2 registers,
//! bit-identical to the scalar `setup_piece`.

use super::scene::View;
use super::setup::{Edge, NARROW, Setup};

/// [`setup_piece`] of four candidate triangles (mesh triangles `ks` of `view`), one per lane of
/// 256-bit registers, with the same IEEE operations in the same order lane by lane (no FMA;
/// `min_pd` / `max_pd` of the corner coordinates as `f64::min` / `max` on the finite values
/// they are, `ceil_pd` / `floor_pd` as [`ceil`] / [`floor`] wherever the result decides
/// anything, `blendv` for the selections, copysign for `signum` of a non-zero area), so the
/// setups are bit-identical to the scalar ones.
///
/// [`setup_piece`]: super::setup::setup_piece
/// [`ceil`]: super::float::ceil
/// [`floor`]: super::float::floor
#[target_feature(enable = "avx,avx2")]
pub(super) fn setup4_avx2(view: &View<'_, '_>, ks: [u32; 4], mesh: u32) -> Setup4 {
    use std::arch::x86_64::*;
    let p = view.p;
    let tri = [
        p.triangles[ks[0] as usize],
        p.triangles[ks[1] as usize],
        p.triangles[ks[2] as usize],
        p.triangles[ks[3] as usize],
    ];
    let proj = p.proj.as_ptr() as *const f64;
    let (w, h) = (view.roi.width as f64, view.roi.height as f64);
    let corner = |c: usize| {
        let v = _mm256_setr_epi64x(
            tri[0][c] as i64,
            tri[1][c] as i64,
            tri[2][c] as i64,
            tri[3][c] as i64,
        );
        let i = _mm256_add_epi64(_mm256_add_epi64(v, v), v);
        // SAFETY: the vertex indices were checked against the vertex count (`check_meshes`).
        unsafe {
            (
                _mm256_add_pd(_mm256_i64gather_pd::<8>(proj, i), _mm256_set1_pd(view.ox)),
                _mm256_add_pd(
                    _mm256_i64gather_pd::<8>(proj.add(1), i),
                    _mm256_set1_pd(view.oy),
                ),
                _mm256_i64gather_pd::<8>(proj.add(2), i),
                v,
            )
        }
    };
    let c = [corner(0), corner(1), corner(2)];
    let zero = _mm256_setzero_pd();
    let front = _mm256_movemask_pd(_mm256_and_pd(
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GT_OQ>(c[0].2, zero),
            _mm256_cmp_pd::<_CMP_GT_OQ>(c[1].2, zero),
        ),
        _mm256_cmp_pd::<_CMP_GT_OQ>(c[2].2, zero),
    )) as u32;
    let min3 = |a: __m256d, b: __m256d, c: __m256d| _mm256_min_pd(_mm256_min_pd(a, b), c);
    let max3 = |a: __m256d, b: __m256d, c: __m256d| _mm256_max_pd(_mm256_max_pd(a, b), c);
    let half = _mm256_set1_pd(0.5);
    let minus_one = _mm256_set1_pd(-1.0);
    // Per lane, the first and last pixel index along one axis whose centre (+½) the triangle's
    // extent along that axis (coordinates a, b, c) can cover, clamped to 0..=limit − 1.
    let span = |a: __m256d, b: __m256d, c: __m256d, limit: f64| {
        let lo = _mm256_ceil_pd(_mm256_max_pd(_mm256_sub_pd(min3(a, b, c), half), minus_one));
        let hi = _mm256_floor_pd(_mm256_min_pd(
            _mm256_sub_pd(max3(a, b, c), half),
            _mm256_set1_pd(limit),
        ));
        (
            _mm256_max_pd(lo, zero),
            _mm256_min_pd(hi, _mm256_set1_pd(limit - 1.0)),
        )
    };
    let (x0, x1) = span(c[0].0, c[1].0, c[2].0, w);
    let (y0, y1) = span(c[0].1, c[1].1, c[2].1, h);
    let boxed = _mm256_and_pd(
        _mm256_cmp_pd::<_CMP_LE_OQ>(x0, x1),
        _mm256_cmp_pd::<_CMP_LE_OQ>(y0, y1),
    );
    let area = _mm256_sub_pd(
        _mm256_mul_pd(_mm256_sub_pd(c[1].0, c[0].0), _mm256_sub_pd(c[2].1, c[0].1)),
        _mm256_mul_pd(_mm256_sub_pd(c[1].1, c[0].1), _mm256_sub_pd(c[2].0, c[0].0)),
    );
    let cull = _mm256_setr_pd(
        view.cull_local(ks[0] as usize),
        view.cull_local(ks[1] as usize),
        view.cull_local(ks[2] as usize),
        view.cull_local(ks[3] as usize),
    );
    let signbit = _mm256_set1_pd(-0.0);
    let abs_area = _mm256_andnot_pd(signbit, area);
    let fine = _mm256_and_pd(
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(area, zero),
            _mm256_cmp_pd::<_CMP_LT_OQ>(abs_area, _mm256_set1_pd(f64::INFINITY)),
        ),
        _mm256_cmp_pd::<_CMP_NGT_UQ>(_mm256_mul_pd(area, cull), zero),
    );
    let ok = _mm256_movemask_pd(_mm256_and_pd(boxed, fine)) as u32;
    let sign = _mm256_or_pd(_mm256_and_pd(area, signbit), _mm256_set1_pd(1.0));
    let wide = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_sub_pd(x1, x0), _mm256_set1_pd(NARROW));
    let mut out = Setup4 {
        ok,
        front,
        mesh,
        base: view.base,
        ks,
        ..Setup4::default()
    };
    // SAFETY: unaligned stores of four lanes into arrays of four.
    let st = |v: __m256d, to: &mut [f64; 4]| unsafe { _mm256_storeu_pd(to.as_mut_ptr(), v) };
    let mut ea = [zero; 3];
    let mut eb = [zero; 3];
    for i in 0..3 {
        let (pp, qq) = (&c[(i + 1) % 3], &c[(i + 2) % 3]);
        // swap = q.key < p.key
        let swap = _mm256_castsi256_pd(_mm256_cmpgt_epi64(pp.3, qq.3));
        let lo_x = _mm256_blendv_pd(pp.0, qq.0, swap);
        let lo_y = _mm256_blendv_pd(pp.1, qq.1, swap);
        let hi_x = _mm256_blendv_pd(qq.0, pp.0, swap);
        let hi_y = _mm256_blendv_pd(qq.1, pp.1, swap);
        let s = _mm256_xor_pd(sign, _mm256_and_pd(swap, signbit));
        let a = _mm256_xor_pd(_mm256_sub_pd(hi_y, lo_y), signbit);
        let b = _mm256_sub_pd(hi_x, lo_x);
        let cc = _mm256_sub_pd(
            _mm256_xor_pd(_mm256_mul_pd(a, lo_x), signbit),
            _mm256_mul_pd(b, lo_y),
        );
        let (a, b, cc) = (
            _mm256_mul_pd(s, a),
            _mm256_mul_pd(s, b),
            _mm256_mul_pd(s, cc),
        );
        let inv_a = _mm256_and_pd(wide, _mm256_div_pd(_mm256_set1_pd(1.0), a));
        let owns = _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_GT_OQ>(a, zero),
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_EQ_OQ>(a, zero),
                _mm256_cmp_pd::<_CMP_GT_OQ>(b, zero),
            ),
        );
        out.owns[i] = _mm256_movemask_pd(owns) as u32;
        st(a, &mut out.a[i]);
        st(b, &mut out.b[i]);
        st(cc, &mut out.c[i]);
        st(inv_a, &mut out.inv_a[i]);
        (ea[i], eb[i]) = (a, b);
    }
    let inv = _mm256_div_pd(_mm256_set1_pd(1.0), abs_area);
    let (d1, d2) = (_mm256_sub_pd(c[1].2, c[0].2), _mm256_sub_pd(c[2].2, c[0].2));
    let qx = _mm256_mul_pd(
        _mm256_add_pd(_mm256_mul_pd(ea[1], d1), _mm256_mul_pd(ea[2], d2)),
        inv,
    );
    let qy = _mm256_mul_pd(
        _mm256_add_pd(_mm256_mul_pd(eb[1], d1), _mm256_mul_pd(eb[2], d2)),
        inv,
    );
    let q0 = _mm256_sub_pd(
        _mm256_sub_pd(c[0].2, _mm256_mul_pd(qx, c[0].0)),
        _mm256_mul_pd(qy, c[0].1),
    );
    // The kept lanes' box is of integers in [0, 2²⁰): exact in i32.
    // SAFETY: unaligned stores of four lanes into arrays of four.
    let sti = |v: __m256d, to: &mut [i32; 4]| unsafe {
        _mm_storeu_si128(to.as_mut_ptr() as *mut __m128i, _mm256_cvttpd_epi32(v))
    };
    sti(x0, &mut out.x0);
    sti(x1, &mut out.x1);
    sti(y0, &mut out.y0);
    sti(y1, &mut out.y1);
    st(q0, &mut out.q0);
    st(qx, &mut out.qx);
    st(qy, &mut out.qy);
    for (corner, q) in c.iter().zip(&mut out.q) {
        st(corner.2, q);
    }
    st(abs_area, &mut out.area);
    out
}

/// Four setups of [`setup4_avx2`], lane-major, and which lanes hold one.
#[derive(Default)]
pub(super) struct Setup4 {
    /// Lanes whose setup covers a pixel centre and is kept (bit per lane).
    pub(super) ok: u32,
    /// Lanes whose triangle lies in front of the near plane (the others need clipping).
    pub(super) front: u32,
    mesh: u32,
    base: u32,
    ks: [u32; 4],
    /// The pixel box, valid in the kept lanes.
    x0: [i32; 4],
    x1: [i32; 4],
    y0: [i32; 4],
    y1: [i32; 4],
    a: [[f64; 4]; 3],
    b: [[f64; 4]; 3],
    c: [[f64; 4]; 3],
    inv_a: [[f64; 4]; 3],
    owns: [u32; 3],
    q0: [f64; 4],
    qx: [f64; 4],
    qy: [f64; 4],
    q: [[f64; 4]; 3],
    area: [f64; 4],
}

impl Setup4 {
    #[inline(always)]
    pub(super) fn get(&self, l: usize) -> Setup {
        Setup {
            id: self.base + self.ks[l],
            mesh: self.mesh,
            clipped: false,
            x0: self.x0[l],
            x1: self.x1[l],
            y0: self.y0[l],
            y1: self.y1[l],
            // Written out: `[0, 1, 2].map` is not inlined and stalls on store forwarding.
            edges: [self.edge(0, l), self.edge(1, l), self.edge(2, l)],
            q0: self.q0[l],
            qx: self.qx[l],
            qy: self.qy[l],
            q: [self.q[0][l], self.q[1][l], self.q[2][l]],
            area: self.area[l],
        }
    }

    #[inline(always)]
    fn edge(&self, i: usize, l: usize) -> Edge {
        Edge {
            a: self.a[i][l],
            inv_a: self.inv_a[i][l],
            b: self.b[i][l],
            c: self.c[i][l],
            owns_ties: self.owns[i] >> l & 1 == 1,
        }
    }
}
