//! Properties of the fast-marching field on randomly jittered spheres (obtuse and near-degenerate
//! triangles included).

use incusreg_geodesic::{FastMarching, Source};
use incusreg_mesh::shapes::icosphere;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn distances_are_finite_zero_at_the_source_and_one_lipschitz_along_edges(
        seed in 0u64..1_000_000,
        jitter in 0.0f64..0.6,
        src in 0u32..642,
    ) {
        let mut m = icosphere(3);
        // Move each vertex by up to `jitter` of an edge (≈ 0.1) in a pseudo-random direction.
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for v in &mut m.vertices {
            for c in v.iter_mut() {
                *c += 0.1 * jitter * next();
            }
        }
        let fm = FastMarching::new(&m).unwrap();
        let d = fm.distances(&[Source::Vertex(src)]).unwrap();
        prop_assert_eq!(d.get(src as usize), Some(0.0));
        for t in &m.triangles {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                let (da, db) = (d.get(a).unwrap(), d.get(b).unwrap());
                prop_assert!(da.is_finite() && da >= 0.0);
                let p = (m.vertices[a], m.vertices[b]);
                let l = ((p.0[0] - p.1[0]).powi(2) + (p.0[1] - p.1[1]).powi(2) + (p.0[2] - p.1[2]).powi(2)).sqrt();
                // Every accepted value is at most a neighbour's plus the edge (the edge update).
                prop_assert!((da - db).abs() <= l * (1.0 + 1e-12) + 1e-12, "edge ({}, {}): {} {} {}", a, b, da, db, l);
            }
        }
    }
}
