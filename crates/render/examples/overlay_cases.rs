//! Draw the ossicles, facial nerve and chorda at the ground-truth pose over each shared case's
//! frame: `cargo run --release -p incusreg-render --example overlay_cases [OUT_DIR]` writes
//! `OUT_DIR/overlay_<case>.png` (default `docs/images`), at half size (960×540).

use std::path::{Path, PathBuf};

use incusreg_mesh::read_mesh;
use incusreg_pnp::{Intrinsics, read_pose};
use incusreg_render::ar::{ArScene, ArStyle, draw_ar};
use incusreg_render::overlay::save_png;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let data = root.join("../shared/data/ossicles");
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or(root.join("docs/images"));
    std::fs::create_dir_all(&out).expect("output folder");
    let camera = Intrinsics::new(50_000.0, 50_000.0, 960.0, 540.0, 1920, 1080).unwrap();
    for case in ["5997", "6088", "6742"] {
        let dir = data.join("cases").join(case);
        let pose = read_pose(dir.join("gt_cam_T_obj.txt")).expect("pose file");
        let meshes: Vec<_> = ["ossicles", "facial_nerve", "chorda"]
            .iter()
            .map(|n| read_mesh(dir.join(format!("{n}.obj"))).expect("mesh"))
            .collect();
        let scene = ArScene {
            ossicles: &meshes[0],
            anatomy: &meshes[1..],
            trajectory: None,
        };
        let mut frame = image::open(dir.join("frame.png")).expect("frame").to_rgb8();
        // The ground truth, every structure outlined alike.
        let r = draw_ar(
            &mut frame,
            &scene,
            &ArStyle::uniform(0.55, true),
            &pose,
            &camera,
        )
        .expect("overlay");
        // Half size keeps the repository small; the full-size overlay is one `incusreg render` away.
        let half = image::imageops::resize(&frame, 960, 540, image::imageops::FilterType::Triangle);
        let path = out.join(format!("overlay_{case}.png"));
        save_png(&half, &path).expect("save");
        println!(
            "{case}: pixels per mesh {:?} -> {}",
            r.pixels_per_mesh(),
            path.display()
        );
    }
}
