//! The camera and pose parsers' fuzz invariants. Shared by the fuzz targets `camera_json`,
//! `pose_json`, `pose_text` and by `crates/pnp/tests/fuzz_regressions.rs` (included there by
//! path, so the kept inputs are held to exactly what the fuzzer asserts).

use std::path::Path;

use incusreg_pnp::{Intrinsics, PnpError, Pose};
use nalgebra::Matrix3;

/// The name errors carry in place of a file.
pub const ORIGIN: &str = "fuzz-input";

fn assert_one_line(e: &PnpError) {
    let message = e.to_string();
    assert!(
        !message.contains(['\n', '\r']),
        "multi-line error: {message:?}"
    );
}

/// A refused camera file gets a one-line message; a parsed one passes the frame checks and its
/// own JSON reads back the same.
pub fn check_camera(text: &str) {
    let k = match Intrinsics::from_json_str(text, Path::new(ORIGIN)) {
        Ok(k) => k,
        Err(e) => return assert_one_line(&e),
    };
    k.validate_frame()
        .expect("a parsed camera passes the frame checks");
    assert!(k.matrix().iter().all(|x| x.is_finite()));
    let again = Intrinsics::from_json_str(&k.to_json().to_string(), Path::new(ORIGIN))
        .expect("a camera's own JSON reads back");
    assert_eq!(k, again);
}

/// A refused pose gets a one-line message; a parsed one is a rotation to working precision with a
/// finite translation within ±`Pose::MAX_TRANSLATION_MM`, and its text form reads back the same.
pub fn check_pose(parsed: Result<Pose, PnpError>) {
    let p = match parsed {
        Ok(p) => p,
        Err(e) => return assert_one_line(&e),
    };
    let r = p.rotation.matrix();
    assert!(r.iter().all(|x| x.is_finite()));
    let orth = (r.transpose() * r - Matrix3::identity()).norm();
    assert!(orth < 1e-9, "|RᵀR − I| = {orth}");
    assert!(
        (r.determinant() - 1.0).abs() < 1e-9,
        "det R = {}",
        r.determinant()
    );
    assert!(
        p.translation
            .iter()
            .all(|x| x.is_finite() && x.abs() <= Pose::MAX_TRANSLATION_MM),
        "{:?}",
        p.translation
    );
    let again = Pose::from_text(&p.to_text(), Path::new(ORIGIN)).expect("to_text reads back");
    // The text holds every bit (shortest round-trip form), but the reader projects R onto the
    // nearest rotation, which moves an already orthonormal R by a few ulps: equal to round-off.
    let dr = (again.rotation.matrix() - p.rotation.matrix()).norm();
    let dt = (again.translation - p.translation).norm();
    assert!(
        dr < 1e-12 && dt <= 1e-12 * (1.0 + p.translation.norm()),
        "to_text reads back {dr:e} / {dt:e} off"
    );
}
