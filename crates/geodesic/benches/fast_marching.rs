//! Single-source fast marching on icospheres of 10k, 164k, 655k and 2.6M vertices (throughput in
//! vertices per second), and the per-mesh set-up (corner frames and obtuse splits).
//!
//! `cargo bench -p incusreg-geodesic --bench fast_marching`

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use incusreg_geodesic::{FastMarching, Source};
use incusreg_mesh::shapes::icosphere;

fn bench(c: &mut Criterion) {
    let mut solve = c.benchmark_group("fmm_solve");
    solve.sample_size(10);
    let mut setup_meshes = Vec::new();
    for s in [5u32, 7, 8, 9] {
        let mesh = icosphere(s);
        let n = mesh.vertices.len();
        let fm = FastMarching::new(&mesh).unwrap();
        solve.throughput(Throughput::Elements(n as u64));
        solve.bench_with_input(BenchmarkId::from_parameter(n), &fm, |b, fm| {
            b.iter(|| fm.distances(&[Source::Vertex(0)]).unwrap())
        });
        setup_meshes.push(mesh);
    }
    solve.finish();
    let mut setup = c.benchmark_group("fmm_setup");
    setup.sample_size(10);
    for mesh in &setup_meshes {
        let n = mesh.vertices.len();
        setup.throughput(Throughput::Elements(n as u64));
        setup.bench_with_input(BenchmarkId::from_parameter(n), mesh, |b, m| {
            b.iter(|| FastMarching::new(m).unwrap())
        });
    }
    setup.finish();
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
