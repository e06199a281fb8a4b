//! Writes the built-in template, `models/ossicles_template.ply`: the mean shape of the three
//! shared cases' ossicles (generalised Procrustes with similarity, the left ear mirrored onto
//! the right ones), in the atlas's vertex order and triangles. A derived file, not a copy of
//! any case.
//!
//! `cargo run --release -p incusreg-fit --example make_template [-- OUT.ply]`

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
    let meshes: Vec<_> = support::CASES
        .iter()
        .map(|c| support::case_mesh(&dir, c))
        .collect();
    let mean = mean_shape(&meshes).expect("the shared cases share one topology");
    incusreg_mesh::write_mesh(&out, &mean).expect("write the template");
    eprintln!(
        "wrote {out}: {} vertices, {} triangles, the mean of cases {}",
        mean.num_vertices(),
        mean.num_triangles(),
        support::CASES.join(", ")
    );
}
