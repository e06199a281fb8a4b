//! Draw the ossicles, facial nerve and chorda at the ground-truth pose over each shared case's
//! frame: `cargo run --release -p incusreg-render --example overlay_cases [OUT_DIR]` writes
//! `OUT_DIR/overlay_<case>.png` (default `docs/images`), at half size (960×540).

use std::path::{Path, PathBuf};

use incusreg_mesh::read_mesh;
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_render::SceneMesh;
use incusreg_render::overlay::{MeshStyle, default_color, draw_overlay, save_png};

fn read_pose(path: &Path) -> Pose {
    let text = std::fs::read_to_string(path).expect("pose file");
    let v: Vec<f64> = text
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .flat_map(|l| {
            l.split_whitespace()
                .map(|x| x.parse::<f64>().expect("number"))
        })
        .collect();
    Pose::from_homogeneous(&nalgebra::Matrix4::from_row_slice(&v)).expect("rigid pose")
}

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
        let pose = read_pose(&dir.join("gt_cam_T_obj.txt"));
        let meshes: Vec<_> = ["ossicles", "facial_nerve", "chorda"]
            .iter()
            .map(|n| read_mesh(dir.join(format!("{n}.obj"))).expect("mesh"))
            .collect();
        let scene: Vec<_> = meshes.iter().map(|m| SceneMesh::new(m, pose)).collect();
        let styles: Vec<_> = (0..3)
            .map(|i| MeshStyle {
                color: default_color(i),
                opacity: 0.55,
                outline: Some([255, 255, 255]),
            })
            .collect();
        let mut frame = image::open(dir.join("frame.png")).expect("frame").to_rgb8();
        let r = draw_overlay(&mut frame, &scene, &styles, &[], &camera).expect("overlay");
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
