//! The kept fuzz inputs of a library crate: `tests/fuzz_regressions/<target>/*` (crashes the fuzz
//! targets found, and outside campaigns' inputs). Included by path into each crate's
//! `tests/fuzz_regressions.rs`, which replays them under `cargo test`.

use std::path::{Path, PathBuf};

/// The files of `<manifest_dir>/tests/fuzz_regressions/<target>`, sorted (a deterministic replay
/// order). Panics when there are none: a replay that replays nothing would pass having tested nothing.
pub fn kept(manifest_dir: &str, target: &str) -> Vec<PathBuf> {
    let dir = Path::new(manifest_dir)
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
}
