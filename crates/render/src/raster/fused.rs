//! The one-band path of small windows (the 64×64 training crops): each candidate triangle is
//! set up and rasterized at once, four set up at a time in AVX2.

use super::band::Band;
use super::candidates::candidates;
use super::coverage::rasterize_setup;
#[cfg(target_arch = "x86_64")]
use super::dispatch::has_avx2;
use super::scene::View;
use super::setup::{Setup, setup_clipped, setup_piece};
#[cfg(target_arch = "x86_64")]
use super::setup4::setup4_avx2;
use super::{PosedScene, Roi};

/// The one-band path of [`rasterize_window`]: each candidate triangle is set up and rasterized at
/// once, in scene order (the order the banded path keeps too), and only the setups that won a
/// pixel are kept in `setups` for the resolve pass. Returns the rectangle they cover. As
/// [`avx2_dispatch`], with 256-bit rows of four columns in the AVX2 build.
///
/// [`rasterize_window`]: super::window::rasterize_window
/// [`avx2_dispatch`]: super::dispatch::avx2_dispatch
pub(super) fn rasterize_fused(
    scene: &PosedScene<'_>,
    roi: Roi,
    band: &mut Band<'_>,
    setups: &mut Vec<Setup>,
    cand: &mut Vec<u32>,
) -> Option<[i32; 4]> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx,avx2,bmi1,bmi2,lzcnt,popcnt")]
        fn avx2(
            scene: &PosedScene<'_>,
            roi: Roi,
            band: &mut Band<'_>,
            setups: &mut Vec<Setup>,
            cand: &mut Vec<u32>,
        ) -> Option<[i32; 4]> {
            rasterize_fused_body::<true>(scene, roi, band, setups, cand)
        }
        if has_avx2() {
            // SAFETY: the CPU has these features (checked just above).
            return unsafe { avx2(scene, roi, band, setups, cand) };
        }
    }
    rasterize_fused_body::<false>(scene, roi, band, setups, cand)
}

/// `AVX`: built for AVX2, and called only where the CPU has it.
#[inline(always)]
fn rasterize_fused_body<const AVX: bool>(
    scene: &PosedScene<'_>,
    roi: Roi,
    band: &mut Band<'_>,
    setups: &mut Vec<Setup>,
    cand: &mut Vec<u32>,
) -> Option<[i32; 4]> {
    let (w, rows) = (roi.width as usize, roi.height as i32);
    let (ox, oy) = (
        scene.camera.cx - roi.x as f64,
        scene.camera.cy - roi.y as f64,
    );
    let mut dirty = [i32::MAX, i32::MAX, i32::MIN, i32::MIN];
    let mut pieces = Vec::new();
    // Inlined into the loop below, so that the setup's fields stay in registers.
    #[inline(always)]
    fn keep<const AVX: bool>(
        s: &Setup,
        band: &mut Band<'_>,
        (w, rows): (usize, i32),
        setups: &mut Vec<Setup>,
        dirty: &mut [i32; 4],
    ) {
        let si = setups.len() as u32;
        if rasterize_setup::<AVX>(s, si, 0, rows - 1, w, band.hit, band.depth) {
            *dirty = [
                dirty[0].min(s.x0),
                dirty[1].min(s.y0),
                dirty[2].max(s.x1),
                dirty[3].max(s.y1),
            ];
            setups.push(*s);
        }
    }
    for (mi, p) in scene.meshes.iter().enumerate() {
        let base = scene.offsets[mi];
        let view = View {
            p,
            ox,
            oy,
            roi,
            base,
        };
        candidates::<AVX>(&view, cand);
        #[cfg(not(target_arch = "x86_64"))]
        let rest: &[u32] = cand;
        #[cfg(target_arch = "x86_64")]
        let rest: &[u32] = if !AVX {
            cand
        } else {
            // Four candidates set up at a time, then rasterized one by one in scene order.
            let mut chunks = cand.chunks_exact(4);
            for chunk in &mut chunks {
                let ks = [chunk[0], chunk[1], chunk[2], chunk[3]];
                // SAFETY: `AVX` is only set in the AVX2 build, run where the CPU has AVX2.
                let four = unsafe { setup4_avx2(&view, ks, mi as u32) };
                for (lane, &k) in ks.iter().enumerate() {
                    if four.front >> lane & 1 == 1 {
                        if four.ok >> lane & 1 == 1 {
                            keep::<AVX>(&four.get(lane), band, (w, rows), setups, &mut dirty);
                        }
                    } else {
                        let tri = &p.triangles[k as usize];
                        let in_front = tri.map(|v| p.proj[v as usize][2] > 0.0);
                        setup_clipped(&view, tri, in_front, (base + k, mi as u32), &mut |s| {
                            pieces.push(s)
                        });
                        for s in pieces.drain(..) {
                            keep::<AVX>(&s, band, (w, rows), setups, &mut dirty);
                        }
                    }
                }
            }
            chunks.remainder()
        };
        for &k in rest {
            let tri = &p.triangles[k as usize];
            let ids = (base + k, mi as u32);
            let in_front = tri.map(|v| p.proj[v as usize][2] > 0.0);
            if in_front[0] & in_front[1] & in_front[2] {
                let c = tri.map(|v| view.corner(v));
                if let Some(s) = setup_piece(c, (ids.0, ids.1, false), roi, view.cull(ids.0)) {
                    keep::<AVX>(&s, band, (w, rows), setups, &mut dirty);
                }
            } else {
                setup_clipped(&view, tri, in_front, ids, &mut |s| pieces.push(s));
                for s in pieces.drain(..) {
                    keep::<AVX>(&s, band, (w, rows), setups, &mut dirty);
                }
            }
        }
    }
    (dirty[0] <= dirty[2]).then_some(dirty)
}
