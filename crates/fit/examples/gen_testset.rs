//! Writes the generated test set (see `synthetic`) to a folder, for looking at: each shared
//! case at each spacing, right and mirrored, with its CT frame.
//!
//! `cargo run --release -p incusreg-fit --example gen_testset -- OUT_DIR`

#[path = "../tests/support/mod.rs"]
mod support;

use support::*;

fn main() {
    let Some(dir) = shared() else {
        eprintln!("the shared ossicles data (../shared/data/ossicles) is not present");
        std::process::exit(2);
    };
    let out = std::path::PathBuf::from(std::env::args().nth(1).expect("OUT_DIR"));
    std::fs::create_dir_all(&out).unwrap();
    for case in CASES {
        let truth = case_mesh(&dir, case);
        for h in SPACINGS {
            for mirror in [false, true] {
                let g = generate(&truth, h, seed(case, h, mirror), mirror);
                let name = format!("{case}_{h}{}", if mirror { "_mirrored" } else { "" });
                incusreg_mesh::write_mesh(out.join(format!("{name}.stl")), &g.patient).unwrap();
                let back = g.frame.inverse();
                let local = incusreg_fit::synthetic::transform_mesh(&g.patient, &back);
                incusreg_mesh::write_mesh(out.join(format!("{name}_case_frame.ply")), &local)
                    .unwrap();
                let s = incusreg_mesh::MeshSummary::of(&g.patient);
                println!(
                    "{name}: {} vertices, {} components, genus {:?}, closed {}, manifold {}",
                    s.vertices, s.components, s.component_genus, s.closed, s.manifold
                );
            }
        }
    }
}
