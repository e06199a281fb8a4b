//! (μ, ν) → 3D inversion cost per pixel: a 4096-pixel crop's worth of queries through
//! `UvInverter::locate` + `Hit::point`, on the synthetic sphere map and, when the shared data is
//! present, on the authors' incus-patch map (ossiclesCoordinateMapping_v2.json) over case 5997.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use incusreg_infer::{AtlasMap, UvInverter, synthetic};

/// Query points spread over the mapped (μ, ν) range, a deterministic low-discrepancy set.
fn queries(n: usize, lo: [f64; 2], hi: [f64; 2]) -> Vec<(f64, f64)> {
    let g = 0.618_033_988_749_894_9;
    (0..n)
        .map(|i| {
            let a = (i as f64 * g).fract();
            let b = (i as f64 + 0.5) / n as f64;
            (lo[0] + a * (hi[0] - lo[0]), lo[1] + b * (hi[1] - lo[1]))
        })
        .collect()
}

fn bench_map(
    c: &mut Criterion,
    name: &str,
    map: &AtlasMap,
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
) {
    let inv = UvInverter::new(map, triangles, 0.01).expect("a mapped mesh");
    let region = map.region();
    let range = |f: &dyn Fn(u32) -> f64| {
        region
            .iter()
            .map(|&v| f(v))
            .fold([f64::INFINITY, f64::NEG_INFINITY], |r, x| {
                [r[0].min(x), r[1].max(x)]
            })
    };
    let mu = range(&|v| map.latitude[v as usize].unwrap());
    let nu = range(&|v| map.longitude[v as usize].unwrap());
    let q = queries(4096, [mu[0], nu[0]], [mu[1], nu[1]]);
    let mut group = c.benchmark_group("invert");
    group.throughput(Throughput::Elements(q.len() as u64));
    group.bench_function(name, |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &(m, n) in &q {
                if let Some(hit) = inv.locate(black_box(m), black_box(n)) {
                    acc += hit.point(vertices)[0];
                }
            }
            acc
        })
    });
    group.finish();
    group_build(c, name, map, triangles);
}

fn group_build(c: &mut Criterion, name: &str, map: &AtlasMap, triangles: &[[u32; 3]]) {
    c.bench_function(&format!("invert_build/{name}"), |b| {
        b.iter(|| UvInverter::new(map, triangles, 0.01).unwrap())
    });
}

/// A map with the mesh it indexes (vertices, triangles).
type MappedMesh = (AtlasMap, Vec<[f64; 3]>, Vec<[u32; 3]>);

/// The authors' v2 map (latitude / longitude, −1 outside the patch) as an [`AtlasMap`].
fn authors_map(dir: &Path) -> Option<MappedMesh> {
    let text = std::fs::read(dir.join("coordmap/ossiclesCoordinateMapping_v2.json")).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&text).ok()?;
    let get = |k: &str| -> Vec<Option<f64>> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().filter(|&x| x >= 0.0))
            .collect()
    };
    let (lat, lon) = (get("latitude"), get("longitude"));
    let mesh = incusreg_mesh::read_mesh(dir.join("cases/5997/ossicles.obj")).ok()?;
    // Latitude is 0 at vertex 2315 and 1 at vertex 1084 (data README).
    let map = AtlasMap {
        north: 2315,
        south: 1084,
        latitude: lat,
        longitude: lon,
    };
    Some((map, mesh.vertices, mesh.triangles))
}

fn benches(c: &mut Criterion) {
    let (mesh, map) = synthetic::uv_sphere(40, 80);
    bench_map(c, "sphere_40x80", &map, &mesh.vertices, &mesh.triangles);
    let shared = incusreg_mesh::shared_data_path();
    match authors_map(&shared) {
        Some((map, v, f)) => bench_map(c, "ossicles_v2_patch", &map, &v, &f),
        None => eprintln!(
            "skipping the ossicles map: {} not present",
            shared.display()
        ),
    }
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
criterion_group! {
    name = invert;
    config = Criterion::default().without_plots();
    targets = benches
}
criterion_main!(invert);
