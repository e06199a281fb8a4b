//! Where the shared real data lives (`../shared/data/ossicles` beside the repository, read in
//! place and never copied into it): the one home of that path for the Rust crates' tests,
//! benchmarks, examples and the demo. `INCUSREG_DATA` overrides it (e.g. on a benchmark machine),
//! as `incusreg.data.shared.data_root()` does on the Python side.

use std::path::PathBuf;

/// The variable that names another folder for the shared data.
pub const ENV_VAR: &str = "INCUSREG_DATA";

/// The shared ossicles data folder: `$INCUSREG_DATA`, else `../shared/data/ossicles` beside the
/// workspace this crate was built in. It may not exist; [`shared_data_dir`] checks.
pub fn shared_data_path() -> PathBuf {
    std::env::var_os(ENV_VAR).map_or_else(
        || {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../../shared/data/ossicles"
            ))
        },
        PathBuf::from,
    )
}

/// [`shared_data_path`] when it is a folder; otherwise `None`, after saying on stderr that the
/// tests or benchmarks needing it are skipped and where it was looked for.
pub fn shared_data_dir() -> Option<PathBuf> {
    let dir = shared_data_path();
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: the shared ossicles data is not present at {} (set {ENV_VAR} to its folder)",
            dir.display()
        );
        None
    }
}
