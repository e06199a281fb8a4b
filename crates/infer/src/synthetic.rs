//! A synthetic mapped surface for tests and benchmarks: a unit sphere with its exact
//! latitude/longitude map, which has both a longitude seam and two poles.

use incusreg_mesh::Mesh;

use crate::AtlasMap;

/// A UV sphere of radius 1 (`rings` latitude bands, `segments` longitudes) with μ = polar angle / π
/// (north pole, vertex 0, μ = 0) and ν = azimuth / 2π (seam at azimuth 0); the south pole is the
/// last vertex.
pub fn uv_sphere(rings: usize, segments: usize) -> (Mesh, AtlasMap) {
    use std::f64::consts::PI;
    let (rings, segments) = (rings.max(2), segments.max(3));
    let mut v = vec![[0.0, 0.0, 1.0]];
    let mut lat = vec![Some(0.0)];
    let mut lon = vec![Some(0.0)];
    for i in 1..rings {
        let th = PI * i as f64 / rings as f64;
        for j in 0..segments {
            let ph = 2.0 * PI * j as f64 / segments as f64;
            v.push([th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()]);
            lat.push(Some(i as f64 / rings as f64));
            lon.push(Some(j as f64 / segments as f64));
        }
    }
    v.push([0.0, 0.0, -1.0]);
    lat.push(Some(1.0));
    lon.push(Some(0.0));
    let south = (v.len() - 1) as u32;
    let ring = |i: usize, j: usize| (1 + (i - 1) * segments + j % segments) as u32;
    let mut f = Vec::new();
    for j in 0..segments {
        f.push([0, ring(1, j), ring(1, j + 1)]);
        f.push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            f.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            f.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    let map = AtlasMap {
        north: 0,
        south,
        latitude: lat,
        longitude: lon,
    };
    (Mesh::new(v, f).expect("a valid sphere"), map)
}
