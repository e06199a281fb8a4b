#![no_main]
//! The atlas map JSON (`AtlasMap::from_json`) and the (μ, ν) → 3D decode over it.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| incusreg_fuzz::infer_checks::check_atlas_map(data));
