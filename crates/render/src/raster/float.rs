//! Branch-free `floor`, `ceil`, min and max: the candidate test, the scalar setup and their
//! SIMD builds round and select with these, so that every path decides alike.

/// 1.5 · 2⁵²: adding and subtracting it rounds an |x| ≤ 2⁵¹ to the nearest integer (the sum lies in
/// [2⁵², 2⁵³), where the spacing of doubles is 1).
const ROUND: f64 = 6_755_399_441_055_744.0;

/// `floor`, exact for |x| ≤ 2⁵¹, inlined (the libm call is not, on the x86-64 baseline) and
/// without branches or integer conversions (a saturating `as i64` is a chain of compares and
/// moves; whether a coordinate lies above or below its rounding is random, so a branch would be
/// mispredicted half the time). Every caller only compares the result with a window of at most
/// 2²⁰ pixels or clamps it to one: beyond 2⁵¹ it is still as far outside, and an infinite
/// coordinate (which gives NaN here) also makes the triangle's area non-finite, which rejects
/// it in `setup_piece` whatever its box.
#[inline(always)]
pub(super) fn floor(x: f64) -> f64 {
    let r = (x + ROUND) - ROUND;
    r - (r > x) as u32 as f64
}

/// `ceil`, as [`floor`].
#[inline(always)]
pub(super) fn ceil(x: f64) -> f64 {
    let r = (x + ROUND) - ROUND;
    r + (r < x) as u32 as f64
}

#[inline(always)]
pub(super) fn lo(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

#[inline(always)]
pub(super) fn hi(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}
