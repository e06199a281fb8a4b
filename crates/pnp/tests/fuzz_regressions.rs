//! Replays the kept fuzz inputs (`tests/fuzz_regressions/<target>/*`: crashes the fuzz targets
//! found, and the inputs of issue 32's external campaign) through the camera and pose parsers,
//! held to exactly the fuzz targets' invariants (`fuzz/src/pnp_checks.rs`, included by path).

use std::path::{Path, PathBuf};

use incusreg_pnp::Pose;

#[path = "../../../fuzz/src/pnp_checks.rs"]
mod pnp_checks;

fn kept(target: &str) -> Vec<(PathBuf, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_regressions")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no kept inputs in {}", dir.display());
    files
        .into_iter()
        .filter_map(|p| {
            // The targets skip inputs that are not UTF-8; so does the replay.
            let text = String::from_utf8(std::fs::read(&p).unwrap()).ok()?;
            Some((p, text))
        })
        .collect()
}

#[test]
fn kept_camera_files_hold_the_fuzz_invariants() {
    for (path, text) in kept("camera_json") {
        eprintln!("{}", path.display());
        pnp_checks::check_camera(&text);
    }
}

#[test]
fn kept_pose_files_hold_the_fuzz_invariants() {
    let origin = Path::new(pnp_checks::ORIGIN);
    for (path, text) in kept("pose_json") {
        eprintln!("{}", path.display());
        pnp_checks::check_pose(Pose::from_bop_json_str(&text, None, origin));
        pnp_checks::check_pose(Pose::from_bop_json_str(&text, Some("5997"), origin));
    }
    for (path, text) in kept("pose_text") {
        eprintln!("{}", path.display());
        pnp_checks::check_pose(Pose::from_text(&text, origin));
    }
}
