//! Writes the built-in template, `models/ossicles_template.ply`: the mean shape of the three
//! shared cases' ossicles (generalised Procrustes with similarity, the left ear mirrored onto
//! the right ones), in the atlas's vertex order and triangles. A derived file, not a copy of
//! any case.
//!
//! `cargo run --release -p incusreg-fit --example make_template [-- OUT.ply [CASE...]]`: with
//! cases, the mean of those only (a leave-one-case-out template for the measurements).

#[path = "../tests/support/mod.rs"]
mod support;

use incusreg_fit::mean_shape;

fn main() {
    let Some(dir) = support::shared() else {
        eprintln!("the shared ossicles data (../shared/data/ossicles) is not present");
        std::process::exit(2);
    };
    let out = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/ossicles_template.ply"
        )
        .into()
    });
    let chosen: Vec<String> = std::env::args().skip(2).collect();
    let cases: Vec<&str> = if chosen.is_empty() {
        support::CASES.to_vec()
    } else {
        chosen.iter().map(String::as_str).collect()
    };
    let meshes: Vec<_> = cases.iter().map(|c| support::case_mesh(&dir, c)).collect();
    let mean = mean_shape(&meshes).expect("the shared cases share one topology");
    incusreg_mesh::write_mesh(&out, &mean).expect("write the template");
    eprintln!(
        "wrote {out}: {} vertices, {} triangles, the mean of cases {}",
        mean.num_vertices(),
        mean.num_triangles(),
        cases.join(", ")
    );
}
