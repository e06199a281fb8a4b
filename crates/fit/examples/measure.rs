//! The measurements of docs/fit_atlas.md, leave one case out: every shared case at every
//! spacing of the generated test set, right and mirrored, fitted with the template made from the
//! other two cases; vertex error against the case's own atlas-topology mesh for the fit and for
//! the similarity-ICP + closest-point baseline, and the pose from a perfect network on each.
//!
//! `cargo run --release -p incusreg-fit --example measure [-- --json out.json] [--cases 5997,...]
//! [--spacings 0.2,...]`

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::Instant;

use incusreg_fit::{FitOptions, fit_atlas};
use serde_json::json;
use support::*;

fn main() {
    let Some(dir) = shared() else {
        eprintln!("the shared ossicles data (../shared/data/ossicles) is not present");
        std::process::exit(2);
    };
    let args: Vec<String> = std::env::args().collect();
    let opt = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let cases: Vec<String> = opt("--cases").map_or_else(
        || CASES.iter().map(|s| s.to_string()).collect(),
        |s| s.split(',').map(str::to_string).collect(),
    );
    let spacings: Vec<f64> = opt("--spacings").map_or_else(
        || SPACINGS.to_vec(),
        |s| s.split(',').map(|x| x.parse().unwrap()).collect(),
    );
    let mirrors: Vec<bool> = match opt("--mirror").as_deref() {
        Some("no") => vec![false],
        Some("yes") => vec![true],
        _ => vec![false, true],
    };
    let no_pose = args.iter().any(|a| a == "--no-pose");
    let mut options = FitOptions::default();
    if let Some(l) = opt("--smoothness") {
        options.deform.smoothness = l.parse().unwrap();
    }
    if let Some(w) = opt("--widths") {
        options.deform.widths_mm = w.split(',').map(|x| x.parse().unwrap()).collect();
    }
    if let Some(w) = opt("--patient-weight") {
        options.deform.patient_weight = w.parse().unwrap();
    }
    if let Some(w) = opt("--smoothing") {
        options.smoothing_iterations = w.parse().unwrap();
    }
    if let Some(w) = opt("--iterations") {
        options.deform.iterations_per_width = w.parse().unwrap();
    }
    if let Some(w) = opt("--centres") {
        options.deform.centres = w.parse().unwrap();
    }
    let map = incusreg_infer::AtlasMap::read(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/atlas_map.json"),
    )
    .unwrap();
    let mut rows = Vec::new();
    println!(
        "| case | spacing | mirrored | side | fit mean / p95 (mm) | baseline mean / p95 (mm) | fit |Δμ|, |Δν| at incus | baseline |Δμ|, |Δν| | surface fit→seg / seg→fit (mm) | oracle pose fit: rot °, lateral mm, depth % | baseline | time (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for case in &cases {
        let truth = case_mesh(&dir, case);
        let template = loo_template(&dir, case);
        let pc = (!no_pose).then(|| pose_case(&dir, case));
        let given = pc.as_ref().map(|pc| oracle_pose(&truth, &truth, pc));
        if let Some(g) = given {
            println!(
                "| {case} | given mesh | | | | | | {:.3}, {:.4}, {:.3} | | |",
                g.0, g.1, g.2
            );
        }
        for &h in &spacings {
            for &mirror in &mirrors {
                let mut g = generate(&truth, h, seed(case, h, mirror), mirror);
                if args.iter().any(|a| a == "--exact") {
                    g.patient = incusreg_fit::synthetic::transform_mesh(&truth, &g.frame);
                }
                let t = Instant::now();
                let fit = match fit_atlas(&g.patient, &template, &options, &mut |_| {}) {
                    Ok(f) => f,
                    Err(e) => {
                        if let incusreg_fit::FitError::Rejected { fit, .. } = &e {
                            let report = &fit.report;
                            if let Some(d) = opt("--debug-dir") {
                                let back = g.frame.inverse();
                                let m = incusreg_fit::synthetic::transform_mesh(&fit.mesh, &back);
                                incusreg_mesh::write_mesh(
                                    format!("{d}/{case}_{h}_{mirror}_fit.ply"),
                                    &m,
                                )
                                .unwrap();
                                std::fs::write(
                                    format!("{d}/{case}_{h}_{mirror}_folded.json"),
                                    serde_json::to_vec(&report.folded_triangles).unwrap(),
                                )
                                .unwrap();
                            }
                            eprintln!(
                                "{}",
                                serde_json::json!({"t": report.timings_ms, "nv": report.input.vertices, "levels": report.deformation.level_folds, "dist": report.deformation.level_distance_mm, "surface": report.surface_distance_mm, "align": report.alignment})
                            );
                        }
                        println!("| {case} | {h} | {mirror} | FAILED: {e} |");
                        continue;
                    }
                };
                let secs = t.elapsed().as_secs_f64();
                if let Some(d) = opt("--dump-dir") {
                    let back = g.frame.inverse();
                    let m = incusreg_fit::synthetic::transform_mesh(&fit.mesh, &back);
                    incusreg_mesh::write_mesh(format!("{d}/{case}_{h}_{mirror}_fit.ply"), &m)
                        .unwrap();
                }
                if args.iter().any(|a| a == "--verbose") {
                    let r = &fit.report;
                    eprintln!(
                        "{}",
                        serde_json::json!({"t": r.timings_ms, "levels": r.deformation.level_folds, "dist": r.deformation.level_distance_mm, "final": r.deformation.final_width_mm, "components": r.input.components})
                    );
                }
                let truth_ct = g.frame.apply_all(&truth.vertices);
                let (fm, fp) = vertex_error(&fit.mesh.vertices, &truth_ct);
                let base = closest_point_baseline(&fit.similarity_mesh, &g.patient);
                let (bm, bp) = vertex_error(&base, &truth_ct);
                let (fmu, fnu) = map_error(&truth_ct, &fit.mesh, &map);
                let base_mesh = incusreg_mesh::Mesh {
                    vertices: base.clone(),
                    triangles: truth.triangles.clone(),
                    normals: None,
                    colors: None,
                };
                let (bmu, bnu) = map_error(&truth_ct, &base_mesh, &map);
                let d = &fit.report.surface_distance_mm;
                let back = g.frame.inverse();
                let in_case = |v: &[[f64; 3]]| incusreg_mesh::Mesh {
                    vertices: back.apply_all(v),
                    triangles: truth.triangles.clone(),
                    normals: None,
                    colors: None,
                };
                let (po, pb) = match &pc {
                    Some(pc) => (
                        Some(oracle_pose(&truth, &in_case(&fit.mesh.vertices), pc)),
                        Some(oracle_pose(&truth, &in_case(&base), pc)),
                    ),
                    None => (None, None),
                };
                let f3 = |p: Option<(f64, f64, f64)>| {
                    p.map_or("-".into(), |p| {
                        format!("{:.2}, {:.3}, {:.2}", p.0, p.1, p.2)
                    })
                };
                println!(
                    "| {case} | {h} | {mirror} | {} | {fm:.3} / {fp:.3} | {bm:.3} / {bp:.3} | {fmu:.3}, {fnu:.3} | {bmu:.3}, {bnu:.3} | {:.3} / {:.3} | {} | {} | {secs:.1} |",
                    fit.report.alignment.side.name(),
                    d.fit_to_patient.mean,
                    d.patient_to_fit.mean,
                    f3(po),
                    f3(pb),
                );
                rows.push(json!({
                    "case": case, "spacing_mm": h, "mirrored": mirror,
                    "side": fit.report.alignment.side.name(),
                    "segmentation_vertices": g.patient.num_vertices(),
                    "fit": {"mean_mm": fm, "p95_mm": fp, "mu_error": fmu, "nu_error": fnu, "oracle_pose": po},
                    "baseline": {"mean_mm": bm, "p95_mm": bp, "mu_error": bmu, "nu_error": bnu, "oracle_pose": pb},
                    "given_mesh_oracle_pose": given,
                    "surface_distance_mm": d,
                    "folds": fit.report.folds,
                    "timings_ms": fit.report.timings_ms,
                    "seconds": secs,
                }));
            }
        }
    }
    if let Some(path) = opt("--json") {
        std::fs::write(&path, serde_json::to_vec_pretty(&rows).unwrap()).unwrap();
    }
}
