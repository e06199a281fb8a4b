//! The shipped network's amodal decoders (two of its five networks' heads) run on the default path
//! only where a decision reads their plane: the trust decision's size check, when the model's
//! calibration can trust a pose. Skipped, saying so, without the shared data or ONNX Runtime.

use incusreg_pnp::Intrinsics;

use crate::{Estimator, EstimatorOptions, FrameEstimate, Hint, Mask};

#[test]
fn the_amodal_decoders_run_only_when_the_trust_decision_can_use_them() {
    let dir = incusreg_mesh::shared_data_path();
    if !dir.is_dir() {
        eprintln!("skipping: the shared ossicles data is not present");
        return;
    }
    if !crate::library_available() {
        eprintln!(
            "skipping: no ONNX Runtime library found (set ORT_DYLIB_PATH or run `make setup`)"
        );
        return;
    }
    let Ok(model) = Estimator::builtin_coordmap() else {
        eprintln!(
            "skipping: no built-in coordinate-map model (models/coordmap.onnx at build time)"
        );
        return;
    };
    let case = dir.join("cases/5997");
    let frame = image::open(case.join("frame.png")).unwrap().to_rgb8();
    let mask = Mask::from_luma(&image::open(case.join("hand_mask.png")).unwrap().to_luma8());
    let k = Intrinsics::read_json(dir.join("camera.json")).unwrap();
    let mesh = incusreg_mesh::read_mesh(case.join("ossicles.obj")).unwrap();
    let mut est = Estimator::new(
        &model,
        None,
        Estimator::builtin_map().unwrap(),
        EstimatorOptions::default(),
    )
    .unwrap();
    if !est.coordmap.meta.amodal || est.coordmap.meta.trust.is_none() {
        eprintln!("skipping: the built-in model has no amodal plane or no trust calibration");
        return;
    }
    let patient = est.prepare(&mesh, "ossicles.obj").unwrap();
    let s = est.coordmap.meta.input_width;
    let mut run = |threshold: f64| -> FrameEstimate {
        est.coordmap.meta.trust.as_mut().unwrap().threshold = threshold;
        est.estimate(&frame, &patient, &k, Hint::Mask(&mask))
            .unwrap()
    };
    // A threshold of 1 trusts no pose (the shipped calibration's): the size check would decide
    // nothing, so the network runs without the plane; one below 1 needs it.
    let (none, some) = (run(1.0), run(0.5));
    assert_eq!(none.network_output.len(), 3 * s * s);
    assert_eq!(some.network_output.len(), 4 * s * s);
    let signals = |e: &FrameEstimate| e.trust.signals.unwrap();
    assert!(!signals(&none).amodal_silhouette && signals(&some).amodal_silhouette);
    // The pose and the calibrated probability do not read the plane: the same either way.
    let (a, b) = (none.outcome.unwrap(), some.outcome.unwrap());
    assert_eq!(a.pose.rotation, b.pose.rotation);
    assert_eq!(a.pose.translation, b.pose.translation);
    assert_eq!(none.trust.p_right, some.trust.p_right);
    assert!(!none.trust.trusted);
    assert!(
        none.trust.reasons[0].contains("calibration trusts no pose"),
        "{:?}",
        none.trust.reasons
    );
}
