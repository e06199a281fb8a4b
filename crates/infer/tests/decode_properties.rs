//! The (μ, ν) → 3D decode on any finite map and any finite prediction (issue 32): `UvInverter`
//! builds or refuses, and every lookup is nowhere or a point on the mesh — finite barycentric
//! coordinates summing to one over in-range vertices, a finite snap distance within the tolerance.
//! Maps are random per-vertex (μ, ν) on an icosphere: folded, collapsed (zero-area images),
//! seam-crossing and partly unmapped, which no real map is.

use incusreg_infer::{AtlasMap, UvInverter};
use incusreg_mesh::shapes::icosphere;
use proptest::prelude::*;

fn finite_prediction() -> impl Strategy<Value = f64> {
    prop_oneof![
        -0.5f64..1.5,
        Just(0.0),
        Just(1.0),
        any::<f64>().prop_filter("finite", |x| x.is_finite()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn every_lookup_is_nowhere_or_a_finite_point_on_the_mesh(
        uv in proptest::collection::vec(
            prop_oneof![
                3 => (0.0f64..=1.0, 0.0f64..=1.0).prop_map(Some),
                1 => (0u8..4, 0u8..4).prop_map(|(a, b)| Some((a as f64 / 3.0, b as f64 / 3.0))),
                1 => Just(None),
            ],
            162,
        ),
        poles in (0u32..162, 0u32..162),
        tolerance in prop_oneof![Just(0.0), 0.0f64..0.5],
        queries in proptest::collection::vec((finite_prediction(), finite_prediction()), 64),
    ) {
        let mesh = icosphere(2);
        let (north, south) = poles;
        let map = AtlasMap {
            north,
            south,
            latitude: uv.iter().map(|p| p.map(|p| p.0)).collect(),
            longitude: uv.iter().map(|p| p.map(|p| p.1)).collect(),
        };
        let Ok(inverter) = UvInverter::new(&map, &mesh.triangles, tolerance) else {
            return Ok(());
        };
        for (mu, nu) in queries {
            let Some(hit) = inverter.locate(mu, nu) else { continue };
            prop_assert!(hit.vertices.iter().all(|&v| (v as usize) < mesh.vertices.len()));
            prop_assert!(hit.barycentric.iter().all(|b| b.is_finite() && *b >= 0.0), "{:?}", hit);
            let sum: f64 = hit.barycentric.iter().sum();
            prop_assert!((sum - 1.0).abs() < 1e-9, "{:?}", hit);
            prop_assert!(hit.distance.is_finite() && hit.distance >= 0.0 && hit.distance <= tolerance);
            let p = hit.point(&mesh.vertices);
            prop_assert!(p.iter().all(|c| c.is_finite() && c.abs() <= 1.0 + 1e-9), "{:?}", p);
        }
    }
}
