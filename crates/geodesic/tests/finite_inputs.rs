//! On any finite mesh a reader accepts — coordinates anywhere within ±10 m, scales from
//! micrometres to metres, needle and flat triangles, collapsed edges — fast marching and the
//! coordinate map never return a distance or a (μ, ν) that is not a number (issue 32).

use incusreg_geodesic::{FastMarching, FrontModel, Region, Source, coordinate_map};
use incusreg_mesh::Mesh;
use incusreg_mesh::shapes::icosphere;
use proptest::prelude::*;

/// An icosphere (162 vertices) stretched per axis, moved, jittered, with `collapse` vertices
/// moved onto a neighbour (zero-length edges, zero-area triangles). Coordinates stay within
/// ±10 m because `Mesh::new` — like every reader — refuses anything else.
fn distorted_sphere(
    scale: [f64; 3],
    offset: [f64; 3],
    jitter: f64,
    collapse: &[(usize, usize)],
    seed: u64,
) -> Mesh {
    let base = icosphere(2);
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mut v: Vec<[f64; 3]> = base
        .vertices
        .iter()
        .map(|p| {
            let mut q = [0.0; 3];
            for k in 0..3 {
                q[k] = (p[k] + 0.1 * jitter * next()) * scale[k] + offset[k];
            }
            q
        })
        .collect();
    for &(a, b) in collapse {
        let (a, b) = (a % v.len(), b % v.len());
        v[a] = v[b];
    }
    Mesh::new(v, base.triangles).expect("within the coordinate bound")
}

fn log_scale() -> impl Strategy<Value = f64> {
    (-6.0f64..3.6).prop_map(|e| 10f64.powf(e))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn fast_marching_distances_are_finite_and_non_negative(
        scale in [log_scale(), log_scale(), log_scale()],
        offset in [-5000.0f64..5000.0, -5000.0f64..5000.0, -5000.0f64..5000.0],
        jitter in 0.0f64..1.0,
        collapse in proptest::collection::vec((0usize..162, 0usize..162), 0..12),
        seed in any::<u64>(),
        vertex_source in 0u32..162,
        point_source in (0u32..320, 0.0f64..1.0, 0.0f64..1.0),
        plane_wave in any::<bool>(),
    ) {
        let m = distorted_sphere(scale, offset, jitter, &collapse, seed);
        let model = if plane_wave { FrontModel::PlaneWave } else { FrontModel::VirtualSource };
        let fm = FastMarching::with_model(&m, model).unwrap();
        let (t, a, b) = point_source;
        let (a, b) = (a.min(1.0 - 1e-9), b * (1.0 - a));
        let sources = [
            Source::Vertex(vertex_source),
            Source::Point { triangle: t, bary: [a, b, 1.0 - a - b] },
        ];
        for srcs in [&sources[..1], &sources[1..], &sources[..]] {
            let d = fm.distances(srcs).unwrap();
            for v in 0..m.vertices.len() {
                // The sphere is connected, collapsed vertices included: every vertex is reached.
                let x = d.get(v);
                prop_assert!(matches!(x, Some(x) if x.is_finite() && x >= 0.0), "vertex {}: {:?}", v, x);
            }
        }
    }

    #[test]
    fn the_coordinate_map_is_finite_where_defined(
        scale in [log_scale(), log_scale(), log_scale()],
        jitter in 0.0f64..0.8,
        seed in any::<u64>(),
    ) {
        let m = distorted_sphere(scale, [0.0; 3], jitter, &[], seed);
        // Vertices 0 and 3 of the icosahedron are antipodal on the undistorted sphere.
        match coordinate_map(&m, Some(0), Some(3), &Region::Whole) {
            Ok(map) => {
                for (lat, lon) in map.latitude.iter().zip(&map.longitude) {
                    for x in lat.iter().chain(lon.iter()) {
                        prop_assert!(x.is_finite() && (0.0..=1.0).contains(x), "{}", x);
                    }
                }
                prop_assert!(map.meridian.iter().flatten().all(|c| c.is_finite()));
            }
            // A refusal is an answer; a non-finite map is not.
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
