//! Time per stage of `fit_atlas` on a CT-like segmentation (0.3 mm, the generated test set's
//! middle spacing) of the built-in template in a random CT frame: checking and smoothing the
//! segmentation, the global alignment (every start's coarse ICP and the final similarity ICP),
//! the non-rigid deformation, the report, and the whole fit. Run `cargo bench -p incusreg-fit`.

use criterion::{Criterion, criterion_group, criterion_main};
use incusreg_fit::surface::Surface;
use incusreg_fit::synthetic::{
    ScanOptions, random_ct_frame, simulate_segmentation, transform_mesh,
};
use incusreg_fit::{FitOptions, Template, align, deform, fit_atlas, icp, prepare, report, smooth};

fn stages(c: &mut Criterion) {
    let template = Template::builtin();
    let seg = simulate_segmentation(&template.mesh, &ScanOptions::at(0.3, 7));
    let patient = transform_mesh(&seg, &random_ct_frame(7, true));
    let o = FitOptions::default();
    let mut g = c.benchmark_group("fit_atlas");
    g.sample_size(10);
    g.bench_function("prepare", |b| {
        b.iter(|| {
            let p = prepare::prepare_patient(&patient, 1.0, template.moments().volume).unwrap();
            smooth::taubin(&p.mesh, o.smoothing_iterations)
        })
    });
    let prepared = prepare::prepare_patient(&patient, 1.0, template.moments().volume).unwrap();
    let smoothed = smooth::taubin(&prepared.mesh, o.smoothing_iterations);
    let surface = Surface::new(&smoothed);
    let samples = icp::strided(&smoothed.vertices, o.patient_samples);
    let run_align = || {
        align::align(
            template.surface(),
            template.moments(),
            &surface,
            &prepared.moments,
            &samples,
            o.side,
            o.icp_iterations,
        )
    };
    g.bench_function("align", |b| b.iter(run_align));
    let sim = run_align().transform;
    let inv = sim.inverse();
    let in_template = Surface::from_parts(
        inv.apply_all(&smoothed.vertices),
        smoothed.triangles.clone(),
    );
    let normals = icp::strided(
        &deform::vertex_normals(&smoothed.vertices, &smoothed.triangles, 1.0),
        o.patient_samples,
    );
    let pulls: Vec<([f64; 3], [f64; 3])> = samples
        .iter()
        .zip(&normals)
        .map(|(&q, &n)| {
            let r = inv.rotation * nalgebra::Vector3::from(n);
            (inv.apply(q), [r.x, r.y, r.z])
        })
        .collect();
    let sign = if inv.is_mirror() { -1.0 } else { 1.0 };
    let run_deform = || {
        deform::deform(
            &template.mesh,
            &in_template,
            sign,
            &pulls,
            &o.deform,
            &mut |_| {},
        )
    };
    g.bench_function("deform", |b| b.iter(run_deform));
    let fitted = incusreg_mesh::Mesh {
        vertices: sim.apply_all(&run_deform().vertices),
        triangles: template.mesh.triangles.clone(),
        normals: None,
        colors: None,
    };
    let given = Surface::new(&prepared.mesh);
    g.bench_function("report", |b| {
        b.iter(|| {
            (
                report::stretch(&template.mesh, &fitted.vertices),
                report::surface_distance(&fitted, &given),
            )
        })
    });
    g.bench_function("whole fit", |b| {
        b.iter(|| fit_atlas(&patient, &template, &o, &mut |_| {}).unwrap())
    });
    g.finish();
}

// No plots: criterion's plotting panics here (`FontUnavailable`: its plotters build finds no font
// to draw text with), so a plain `cargo bench` would end in a panic; the figures are the medians.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = stages
}
criterion_main!(benches);
