#![no_main]
//! The ONNX model metadata contract (`ModelMeta::parse`), as `key=value` lines.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| incusreg_fuzz::infer_checks::check_model_meta(data));
