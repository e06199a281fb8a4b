//! Replays the kept fuzz inputs (`tests/fuzz_regressions/<target>/*`: crashes the fuzz targets
//! found, and the inputs of issue 32's external campaign) through the camera and pose parsers,
//! held to exactly the fuzz targets' invariants (`fuzz/src/pnp_checks.rs`, included by path).

use std::path::{Path, PathBuf};

use incusreg_pnp::Pose;

#[path = "../../../fuzz/src/kept.rs"]
mod kept;
#[path = "../../../fuzz/src/pnp_checks.rs"]
mod pnp_checks;

/// The kept inputs of `target` that are UTF-8, with their text: the targets skip the others, and
/// so does the replay.
fn kept_text(target: &str) -> Vec<(PathBuf, String)> {
    kept::kept(env!("CARGO_MANIFEST_DIR"), target)
        .into_iter()
        .filter_map(|p| {
            let text = String::from_utf8(std::fs::read(&p).unwrap()).ok()?;
            Some((p, text))
        })
        .collect()
}

#[test]
fn kept_camera_files_hold_the_fuzz_invariants() {
    for (path, text) in kept_text("camera_json") {
        eprintln!("{}", path.display());
        pnp_checks::check_camera(&text);
    }
}

#[test]
fn kept_pose_files_hold_the_fuzz_invariants() {
    let origin = Path::new(pnp_checks::ORIGIN);
    for (path, text) in kept_text("pose_json") {
        eprintln!("{}", path.display());
        pnp_checks::check_pose(Pose::from_bop_json_str(&text, None, origin));
        pnp_checks::check_pose(Pose::from_bop_json_str(&text, Some("5997"), origin));
    }
    for (path, text) in kept_text("pose_text") {
        eprintln!("{}", path.display());
        pnp_checks::check_pose(Pose::from_text(&text, origin));
    }
}
