//! Replays the kept fuzz inputs (`tests/fuzz_regressions/<target>/*`: crashes the fuzz targets
//! found) through the model-metadata parser, held to exactly the fuzz target's invariants
//! (`fuzz/src/infer_checks.rs`, included by path).

// The atlas-map checks are included with the file and not replayed here (no kept input yet).
#[allow(dead_code)]
#[path = "../../../fuzz/src/infer_checks.rs"]
mod infer_checks;
#[path = "../../../fuzz/src/kept.rs"]
mod kept;

#[test]
fn kept_model_metadata_holds_the_fuzz_invariants() {
    for path in kept::kept(env!("CARGO_MANIFEST_DIR"), "model_meta") {
        eprintln!("{}", path.display());
        infer_checks::check_model_meta(&std::fs::read(&path).unwrap());
    }
}
