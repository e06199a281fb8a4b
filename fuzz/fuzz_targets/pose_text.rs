#![no_main]
//! The 4×4 text pose (`Pose::from_text`, like `gt_cam_T_obj.txt`) on arbitrary text.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let origin = Path::new(incusreg_fuzz::pnp_checks::ORIGIN);
        incusreg_fuzz::pnp_checks::check_pose(incusreg_pnp::Pose::from_text(text, origin));
    }
});
