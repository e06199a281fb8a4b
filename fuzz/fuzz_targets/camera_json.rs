#![no_main]
//! Camera JSON (`Intrinsics::from_json_str`, every accepted layout) on arbitrary text.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        incusreg_fuzz::pnp_checks::check_camera(text);
    }
});
