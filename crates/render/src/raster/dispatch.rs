//! The run-time choice between the x86-64 baseline and the AVX2 builds of the hot loops.

/// Whether to run the AVX2 builds of the hot loops (see `avx2_dispatch`).
#[cfg(target_arch = "x86_64")]
#[inline]
pub(super) fn has_avx2() -> bool {
    #[cfg(test)]
    if super::tests::BASELINE_ONLY.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("bmi1")
        && std::arch::is_x86_feature_detected!("bmi2")
        && std::arch::is_x86_feature_detected!("lzcnt")
        && std::arch::is_x86_feature_detected!("popcnt")
}

/// `fn name(args) -> ret` that calls `body(args)` (an `#[inline(always)]` function) compiled
/// for AVX2 when the CPU has it, else as built for the x86-64 baseline. Both builds run the same
/// IEEE operations in the same order — Rust never contracts a multiply and an add into an FMA on
/// its own, and FMA is not enabled — so their results are bit-identical; the AVX2 build is faster
/// because these loops are bound by the number of instructions retired, and VEX three-operand
/// instructions spare most of the register copies of two-operand SSE2 code (the 64×64 incus
/// crop: ~20 % less CPU time).
macro_rules! avx2_dispatch {
    ($(#[$m:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? => $body:ident) => {
        $(#[$m])*
        fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx,avx2,bmi1,bmi2,lzcnt,popcnt")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                if $crate::raster::dispatch::has_avx2() {
                    // SAFETY: the CPU has these features (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}

// A path for the macro, so that the files of the rasterizer import it by name.
pub(super) use avx2_dispatch;
