#![no_main]
//! BOP pose JSON (`Pose::from_bop_json_str`: an object, a one-entry list, or a keyed map) on
//! arbitrary text, with and without a key.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let origin = Path::new(incusreg_fuzz::pnp_checks::ORIGIN);
        incusreg_fuzz::pnp_checks::check_pose(incusreg_pnp::Pose::from_bop_json_str(text, None, origin));
        incusreg_fuzz::pnp_checks::check_pose(incusreg_pnp::Pose::from_bop_json_str(text, Some("5997"), origin));
    }
});
