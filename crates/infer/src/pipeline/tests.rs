use std::io::Write;

use image::RgbImage;
use incusreg_mesh::Mesh;
use incusreg_pnp::{Intrinsics, Pose};
use nalgebra::{Rotation3, Vector3};
use serde_json::json;

use super::*;
use crate::invert::tests::uv_sphere;
use crate::onnx_fixture::{identity_coordmap, max_locator};
use crate::{BBox, Mask, ModelKind, ModelSource, Network, SessionOptions, coordmap_id};

const RADIUS: f64 = 1.5;

/// A frame whose pixels encode what a perfect network would output — red = visible,
/// green = μ, blue = ν (8 bits each) — of a sphere of radius `RADIUS` with the exact
/// latitude/longitude map, ray-traced at `pose`.
fn coded_frame(k: &Intrinsics, pose: &Pose) -> RgbImage {
    let c = pose.translation;
    RgbImage::from_fn(k.width, k.height, |col, row| {
        let d = Vector3::new(
            (col as f64 + 0.5 - k.cx) / k.fx,
            (row as f64 + 0.5 - k.cy) / k.fy,
            1.0,
        );
        let (a, b, cc) = (d.dot(&d), -2.0 * d.dot(&c), c.dot(&c) - RADIUS * RADIUS);
        let disc = b * b - 4.0 * a * cc;
        if disc < 0.0 {
            return image::Rgb([0, 0, 0]);
        }
        let s = (-b - disc.sqrt()) / (2.0 * a);
        let x = pose.rotation.inverse() * (d * s - c);
        let mu = (x.z / RADIUS).clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
        let nu = (x.y.atan2(x.x) / (2.0 * std::f64::consts::PI)).rem_euclid(1.0);
        image::Rgb([255, (mu * 255.0).round() as u8, (nu * 255.0).round() as u8])
    })
}

fn temp_model(bytes: &[u8]) -> tempfile::NamedTempFile {
    let mut f = tempfile::Builder::new().suffix(".onnx").tempfile().unwrap();
    f.write_all(bytes).unwrap();
    f
}

struct Fixture {
    estimator: Estimator,
    patient: Patient,
    k: Intrinsics,
    _files: Vec<tempfile::NamedTempFile>,
}

fn fixture() -> Option<Fixture> {
    if !crate::library_available() {
        eprintln!(
            "skipping: no ONNX Runtime library found (set ORT_DYLIB_PATH or run `make setup`)"
        );
        return None;
    }
    let (v, f, map) = uv_sphere(24, 48);
    let v: Vec<[f64; 3]> = v.iter().map(|p| p.map(|x| x * RADIUS)).collect();
    let mesh = Mesh::new(v, f).unwrap();
    let id = coordmap_id(&mesh.triangles, map.north, map.south, &map.region());
    let coord = temp_model(&identity_coordmap(64, 1.3, &id));
    let loc = temp_model(&max_locator(64, 48));
    let mut estimator = Estimator::new(
        &ModelSource::File(coord.path().to_path_buf()),
        Some(ModelSource::File(loc.path().to_path_buf())),
        (map, "sphere map".into()),
        EstimatorOptions::default(),
    )
    .unwrap();
    estimator.load_locator().unwrap();
    let patient = estimator.prepare(&mesh, "sphere.obj").unwrap();
    let k = Intrinsics::new(50_000.0, 50_000.0, 320.0, 240.0, 640, 480).unwrap();
    Some(Fixture {
        estimator,
        patient,
        k,
        _files: vec![coord, loc],
    })
}

fn truth() -> Pose {
    Pose::new(
        Rotation3::from_euler_angles(0.6, -0.3, 0.4),
        Vector3::new(0.3, -0.2, 400.0),
    )
}

fn check_pose(est: &FrameEstimate, gt: &Pose) {
    let r = est
        .outcome
        .as_ref()
        .unwrap_or_else(|e| panic!("not found: {}", e.reason));
    let rot = (r.pose.rotation.inverse() * gt.rotation)
        .angle()
        .to_degrees();
    // The sphere's centre is the object origin: t is its camera-frame position.
    let dt = r.pose.translation - gt.translation;
    eprintln!(
        "rotation error {rot:.4}°, t error {:.4} {:.4} {:.4} mm, inliers {}/{}",
        dt.x,
        dt.y,
        dt.z,
        r.inlier_count,
        est.correspondences.image.len()
    );
    assert!(rot < 0.5, "rotation error {rot}°");
    assert!(
        dt.x.abs() < 0.01 && dt.y.abs() < 0.01,
        "lateral error {dt:?}"
    );
    // Depth at f = 50,000 px and 400 mm is only seen through the image scale (≈ 0.1 % per 0.4 mm).
    assert!(dt.z.abs() < 2.0, "depth error {}", dt.z);
    assert!(r.inlier_count as f64 > 0.8 * est.correspondences.image.len() as f64);
}

#[test]
fn full_chain_recovers_a_known_pose_through_the_locator() {
    let Some(mut fx) = fixture() else { return };
    let gt = truth();
    let frame = coded_frame(&fx.k, &gt);
    let est = fx
        .estimator
        .estimate(&frame, &fx.patient, &fx.k, Hint::Locate)
        .unwrap();
    let b = est.bbox.unwrap();
    // The network's visible region (here the whole disc) gives the same box, up to a crop pixel.
    let v = est.visible_bbox.unwrap();
    let step = est.crop.unwrap().side / 64.0;
    assert!(
        (v.x - b.x).abs() < 1.5 * step && (v.w - b.w).abs() < 3.0 * step,
        "{v:?} vs {b:?}"
    );
    // The sphere projects to a disc of radius ≈ f r / z = 187.5 px around (357.5, 215).
    let (u, v) = (
        320.0 + 50_000.0 * 0.3 / 400.0,
        240.0 - 50_000.0 * 0.2 / 400.0,
    );
    assert!(
        (b.x + b.w / 2.0 - u).abs() < 10.0 && (b.y + b.h / 2.0 - v).abs() < 10.0,
        "{b:?}"
    );
    assert!((b.w - 375.0).abs() < 20.0, "{b:?}");
    check_pose(&est, &gt);
    assert!(est.timings.total >= est.timings.unet + est.timings.pnp);
    let j = est.to_json();
    assert_eq!(j["found"], true);
    assert_eq!(j["cam_R_m2c"].as_array().unwrap().len(), 9);
    assert_eq!(j["cam_T_obj"][3], json!([0.0, 0.0, 0.0, 1.0]));
    assert!(j["std_rot_deg"].as_f64().unwrap() > 0.0);
}

/// A wider frame than the fixture's with the coded sphere and, right of it, a 300 × 300 patch
/// of one colour: (camera, true pose, frame). The sphere is a disc of radius ≈ 125 px around
/// (556.7, 240); the patch is larger, and its crop (1.3 × 300 px around x = 1050) stays right
/// of x = 855, so it does not reach the sphere.
fn sphere_beside_a_patch(colour: [u8; 3]) -> (Intrinsics, Pose, RgbImage) {
    let k = Intrinsics::new(50_000.0, 50_000.0, 640.0, 240.0, 1280, 480).unwrap();
    let gt = Pose::new(
        Rotation3::from_euler_angles(0.6, -0.3, 0.4),
        Vector3::new(-1.0, 0.0, 600.0),
    );
    let mut frame = coded_frame(&k, &gt);
    for row in 90..390 {
        for col in 900..1200 {
            frame.put_pixel(col, row, image::Rgb(colour));
        }
    }
    (k, gt, frame)
}

/// The locator's first blob (larger, and as confident) is a bright patch the coordinate-map
/// network sees nothing in (blue: no visibility channel); the next blob is the incus, and it
/// is the one kept.
#[test]
fn a_larger_false_blob_of_the_locator_gives_way_to_the_incus() {
    let Some(mut fx) = fixture() else { return };
    let (k, gt, frame) = sphere_beside_a_patch([0, 0, 255]);
    let est = fx
        .estimator
        .estimate(&frame, &fx.patient, &k, Hint::Locate)
        .unwrap();
    let b = est.bbox.unwrap();
    assert!((b.x + b.w / 2.0 - 556.7).abs() < 15.0, "{b:?}");
    check_pose(&est, &gt);
    // The report names the second blob, and the patch (all 1) as the runner-up.
    let l = est.located.unwrap();
    assert_eq!((l.blobs, l.chosen), (2, 1));
    assert!(
        l.mean_probability < 1.0 && l.mean_probability > 0.5,
        "{l:?}"
    );
    assert_eq!(l.runner_up_mean_probability, Some(1.0));
    assert_eq!(est.to_json()["locator"]["chosen"], 1);
    assert_eq!(
        est.to_json()["locator"]["unsure"],
        l.mean_probability < 0.75
    );
    // With the first blob only: the patch, where nothing is seen.
    fx.estimator.options.locate_candidates = 1;
    let est = fx
        .estimator
        .estimate(&frame, &fx.patient, &k, Hint::Locate)
        .unwrap();
    let b = est.bbox.unwrap();
    assert!((b.x + b.w / 2.0 - 1050.0).abs() < 25.0, "{b:?}");
    assert!(est.outcome.unwrap_err().reason.contains("sees no incus"));
}

/// A larger blob the locator is lukewarm about (grey: 0.59 in every channel) ranks below the
/// incus it is sure of, so the incus is the first candidate, even with one candidate only.
#[test]
fn the_locator_s_most_confident_blob_comes_first_not_its_largest() {
    let Some(mut fx) = fixture() else { return };
    let (k, gt, frame) = sphere_beside_a_patch([150, 150, 150]);
    fx.estimator.options.locate_candidates = 1;
    let est = fx
        .estimator
        .estimate(&frame, &fx.patient, &k, Hint::Locate)
        .unwrap();
    let b = est.bbox.unwrap();
    assert!((b.x + b.w / 2.0 - 556.7).abs() < 15.0, "{b:?}");
    check_pose(&est, &gt);
    let l = est.located.unwrap();
    assert_eq!((l.blobs, l.chosen), (2, 0));
    let runner_up = l.runner_up_mean_probability.unwrap();
    assert!((runner_up - 150.0 / 255.0).abs() < 1e-3, "{l:?}");
    assert!(l.mean_probability > runner_up);
    // The lukewarm patch alone would be flagged; the incus is not.
    assert!(!l.unsure());
    let patch = Located {
        mean_probability: runner_up,
        ..l
    };
    assert!(patch.unsure());
}

#[test]
fn full_chain_with_a_bbox_and_with_a_mask() {
    let Some(mut fx) = fixture() else { return };
    let gt = truth();
    let frame = coded_frame(&fx.k, &gt);
    let bbox = BBox::new(170.0, 27.5, 375.0, 375.0).unwrap();
    let est = fx
        .estimator
        .estimate(&frame, &fx.patient, &fx.k, Hint::BBox(bbox))
        .unwrap();
    assert!(est.timings.locate < 1.0);
    check_pose(&est, &gt);
    assert!(est.located.is_none() && est.to_json()["locator"].is_null());
    let mask = Mask {
        width: 640,
        height: 480,
        data: frame.pixels().map(|p| p[0] > 0).collect(),
    };
    let est = fx
        .estimator
        .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
        .unwrap();
    check_pose(&est, &gt);
}

/// The network misses the right half of the incus (no visibility there); a mask of all of it
/// only restricts the network's pixels, unless it is declared the silhouette.
#[test]
fn a_mask_declared_the_silhouette_replaces_the_networks_visibility() {
    let Some(mut fx) = fixture() else { return };
    let gt = truth();
    let mut frame = coded_frame(&fx.k, &gt);
    let mask = Mask {
        width: 640,
        height: 480,
        data: frame.pixels().map(|p| p[0] > 0).collect(),
    };
    for (col, _, p) in frame.enumerate_pixels_mut() {
        if col > 357 {
            p[0] = 0;
        }
    }
    let restricted = fx
        .estimator
        .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
        .unwrap();
    fx.estimator.options.mask_is_silhouette = true;
    let silhouette = fx
        .estimator
        .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
        .unwrap();
    let (a, b) = (restricted.mask_pixels, silhouette.mask_pixels);
    assert!(
        (a as f64) < 0.6 * b as f64 && (a as f64) > 0.4 * b as f64,
        "{a} vs {b}"
    );
    let plane = 64 * 64;
    let crop = silhouette.crop.unwrap();
    for (p, &v) in silhouette.network_output[..plane].iter().enumerate() {
        let (x, y) = crop.pixel_to_frame((p % 64) as f64, (p / 64) as f64);
        assert_eq!(v, if mask.contains(x, y) { 1.0 } else { 0.0 });
    }
    check_pose(&silhouette, &gt);
}

#[test]
fn no_incus_gives_not_found_with_a_reason() {
    let Some(mut fx) = fixture() else { return };
    // Uniform: no image at all, whatever the hint.
    let uniform = RgbImage::new(640, 480);
    for hint in [
        Hint::Locate,
        Hint::BBox(BBox::new(10.0, 10.0, 50.0, 50.0).unwrap()),
    ] {
        let est = fx
            .estimator
            .estimate(&uniform, &fx.patient, &fx.k, hint)
            .unwrap();
        assert_eq!(
            est.outcome.unwrap_err().reason,
            "the frame is uniform (every pixel [0, 0, 0]): no image to register"
        );
    }
    // Black but for one pixel: an image, with no incus in it.
    let mut black = RgbImage::new(640, 480);
    black.put_pixel(639, 479, image::Rgb([1, 1, 1]));
    let est = fx
        .estimator
        .estimate(&black, &fx.patient, &fx.k, Hint::Locate)
        .unwrap();
    assert!(
        est.outcome
            .unwrap_err()
            .reason
            .contains("locator found no incus")
    );
    let est = fx
        .estimator
        .estimate(
            &black,
            &fx.patient,
            &fx.k,
            Hint::BBox(BBox::new(10.0, 10.0, 50.0, 50.0).unwrap()),
        )
        .unwrap();
    assert!(est.outcome.unwrap_err().reason.contains("sees no incus"));
    let empty = Mask {
        width: 640,
        height: 480,
        data: vec![false; 640 * 480],
    };
    let est = fx
        .estimator
        .estimate(&black, &fx.patient, &fx.k, Hint::Mask(&empty))
        .unwrap();
    assert!(est.outcome.unwrap_err().reason.contains("mask is empty"));
}

#[test]
fn bad_input_is_an_error() {
    let Some(mut fx) = fixture() else { return };
    let small = RgbImage::new(320, 240);
    let e = fx
        .estimator
        .estimate(&small, &fx.patient, &fx.k, Hint::Locate)
        .unwrap_err();
    assert!(
        e.is_input() && e.to_string().contains("camera is for 640×480"),
        "{e}"
    );
    // A frame of its camera's size but smaller than the network's crop: refused by its size.
    let (iw, ih) = (
        fx.estimator.coordmap_meta().input_width as u32,
        fx.estimator.coordmap_meta().input_height as u32,
    );
    let (sw, sh) = (iw - 1, ih - 1);
    let k_small = Intrinsics::microscope(sw, sh);
    let e = fx
        .estimator
        .estimate(&RgbImage::new(sw, sh), &fx.patient, &k_small, Hint::Locate)
        .unwrap_err();
    assert!(
        e.is_input()
            && e.to_string()
                == format!(
                    "the frame is {sw}×{sh} pixels, smaller than the model's {iw}×{ih} crop"
                ),
        "{e}"
    );
    let tiny = RgbImage::new(1, 1);
    assert!(
        fx.estimator
            .estimate(&tiny, &fx.patient, &fx.k, Hint::Locate)
            .unwrap_err()
            .is_input()
    );
    let mask = Mask {
        width: 10,
        height: 10,
        data: vec![true; 100],
    };
    let frame = RgbImage::new(640, 480);
    assert!(
        fx.estimator
            .estimate(&frame, &fx.patient, &fx.k, Hint::Mask(&mask))
            .unwrap_err()
            .is_input()
    );
    // A mesh with another vertex count, and one with other triangles (another coordmap id).
    let (v, f, _) = uv_sphere(12, 20);
    let e = fx
        .estimator
        .prepare(&Mesh::new(v, f).unwrap(), "other.obj")
        .unwrap_err();
    assert!(e.to_string().contains("not in atlas correspondence"), "{e}");
    assert!(
        e.to_string().contains("incusreg fit-atlas other.obj"),
        "{e}"
    );
    let mut t = fx.patient.triangles.clone();
    t.swap(0, 1);
    let e = fx
        .estimator
        .prepare(&Mesh::new(fx.patient.vertices.clone(), t).unwrap(), "x.obj")
        .unwrap_err();
    assert!(e.to_string().contains("does not match the model"), "{e}");
    assert!(e.to_string().contains("incusreg fit-atlas x.obj"), "{e}");
}

#[test]
fn models_breaking_the_contract_are_refused() {
    if !crate::library_available() {
        eprintln!("skipping: no ONNX Runtime library found");
        return;
    }
    let opts = SessionOptions::default();
    let load = |bytes: &[u8], kind| {
        let f = temp_model(bytes);
        Network::load(&ModelSource::File(f.path().to_path_buf()), kind, &opts).map(|n| n.meta)
    };
    let ok = load(&identity_coordmap(32, 1.5, "00"), ModelKind::CoordMap).unwrap();
    assert_eq!(
        (ok.input_width, ok.crop_scale, ok.coordmap_id.as_deref()),
        (32, Some(1.5), Some("00"))
    );
    let e = load(&identity_coordmap(32, 1.5, "00"), ModelKind::Locator).unwrap_err();
    assert!(
        e.to_string()
            .contains("is a coordmap model, expected a locator"),
        "{e}"
    );
    let e = load(&max_locator(16, 8), ModelKind::CoordMap).unwrap_err();
    assert!(e.is_input(), "{e}");
    let e = load(b"not an onnx file", ModelKind::CoordMap).unwrap_err();
    assert!(
        e.is_input() && e.to_string().contains("not a loadable ONNX model"),
        "{e}"
    );
    // Metadata that contradicts the graph: 32 declared, 16 in the graph.
    let mut meta = crate::onnx_fixture::coordmap_metadata(32, 1.5, "00");
    let bytes =
        crate::onnx_fixture::model("Identity", None, &[-1, 3, 16, 16], &[-1, 3, 16, 16], &meta);
    let e = load(&bytes, ModelKind::CoordMap).unwrap_err();
    assert!(e.to_string().contains("expected [N, 3, 32, 32]"), "{e}");
    // A layout with the amodal plane needs four output channels.
    let mut amodal = crate::onnx_fixture::coordmap_metadata(32, 1.5, "00");
    amodal.retain(|(k, _)| *k != "incusreg.output_layout");
    amodal.push(("incusreg.output_layout", "mask,mu,nu,amodal".into()));
    let bytes = crate::onnx_fixture::model(
        "Identity",
        None,
        &[-1, 3, 32, 32],
        &[-1, 3, 32, 32],
        &amodal,
    );
    let e = load(&bytes, ModelKind::CoordMap).unwrap_err();
    assert!(e.to_string().contains("expected [N, 4, 32, 32]"), "{e}");
    meta.retain(|(k, _)| *k != "incusreg.crop_scale");
    let bytes =
        crate::onnx_fixture::model("Identity", None, &[-1, 3, 32, 32], &[-1, 3, 32, 32], &meta);
    let e = load(&bytes, ModelKind::CoordMap).unwrap_err();
    assert!(
        e.to_string().contains("incusreg.crop_scale is missing"),
        "{e}"
    );
    let missing = Network::load(
        &ModelSource::File("/nonexistent/m.onnx".into()),
        ModelKind::CoordMap,
        &opts,
    );
    assert!(
        missing
            .err()
            .unwrap()
            .to_string()
            .starts_with("/nonexistent/m.onnx: ")
    );
}
