//! What the fuzz targets assert about a parse, beyond "no panic, no hang, no runaway memory"
//! (which libFuzzer watches itself: `-timeout`, `-rss_limit_mb`). One module per library crate;
//! each is also included by path into that crate's `tests/fuzz_regressions.rs`, which replays the
//! kept inputs under `cargo test` (listing them with `kept.rs`, included by path the same way).

pub mod infer_checks;
pub mod mesh_checks;
pub mod pnp_checks;
