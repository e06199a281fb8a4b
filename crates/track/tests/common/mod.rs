//! Test sequences with exact truth: re-views of a shared real frame (a camera that rotates about
//! its centre sees the frame warped by K R K⁻¹ and the truth moved by R exactly; `incusreg_eval::reviews`),
//! made one frame at a time, with a slow brightness drift and pixel noise.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use image::{GrayImage, RgbImage};
use incusreg_eval::reviews::re_view;
use incusreg_infer::{BBox, Estimator, EstimatorSettings, Mask, Patient, SessionOptions};
use incusreg_pnp::{Intrinsics, Pose};
use incusreg_track::TrackerOptions;
use nalgebra::{Rotation3, Unit, Vector3};

pub fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ossicles");
    p.is_dir().then_some(p)
}

/// Why the real-data tests cannot run here, if they cannot.
pub fn skip_reason() -> Option<&'static str> {
    if shared().is_none() {
        return Some("the shared ossicles data (../shared/data/ossicles) is not present");
    }
    if !incusreg_infer::library_available() {
        return Some("no ONNX Runtime library found (set ORT_DYLIB_PATH or run `make setup`)");
    }
    if Estimator::builtin_coordmap().is_err() {
        return Some("no built-in coordinate-map model (models/coordmap.onnx at build time)");
    }
    None
}

pub struct Case {
    pub frame: RgbImage,
    pub mask: GrayImage,
    pub k: Intrinsics,
    pub gt: Pose,
    pub mesh: incusreg_mesh::Mesh,
}

impl Case {
    /// The centroid of the ossicles mesh's vertices (CT frame, mm): the point whose image path
    /// the path error follows.
    pub fn centroid(&self) -> nalgebra::Point3<f64> {
        let n = self.mesh.vertices.len() as f64;
        let s = self
            .mesh
            .vertices
            .iter()
            .fold([0.0; 3], |a, v| [a[0] + v[0], a[1] + v[1], a[2] + v[2]]);
        nalgebra::Point3::new(s[0] / n, s[1] / n, s[2] / n)
    }
}

pub fn case(id: &str) -> Case {
    let dir = shared().unwrap();
    let c = dir.join("cases").join(id);
    Case {
        frame: image::open(c.join("frame.png")).unwrap().to_rgb8(),
        mask: image::open(c.join("hand_mask.png")).unwrap().to_luma8(),
        k: Intrinsics::read_json(dir.join("camera.json")).unwrap(),
        gt: Pose::read_text(c.join("gt_cam_T_obj.txt")).unwrap(),
        mesh: incusreg_mesh::read_mesh(c.join("ossicles.obj")).unwrap(),
    }
}

/// The built-in model and the patient's mesh prepared, and the tracker's default options.
pub fn estimator(case: &Case) -> (Estimator, Patient, TrackerOptions) {
    // The threads `incusreg track` and the Python Tracker give the network by default.
    let settings = EstimatorSettings {
        threads: incusreg_track::network_threads(None, true),
        ..EstimatorSettings::default()
    };
    let options = settings.options(SessionOptions::default()).unwrap();
    let est = Estimator::new(
        &Estimator::builtin_coordmap().unwrap(),
        None,
        Estimator::builtin_map().unwrap(),
        options,
    )
    .unwrap();
    let patient = est.prepare(&case.mesh, "ossicles.obj").unwrap();
    let tracker =
        TrackerOptions::from_settings(&settings, SessionOptions::default(), None, true).unwrap();
    (est, patient, tracker)
}

/// The camera's rotation at frame `i`: a roll about the optical axis of `roll_deg` per frame and a
/// pan about the camera's y axis of `pan_deg` per frame, plus `cut_deg` of roll on the three frames
/// from `cut_at` (a cut away and back).
#[derive(Debug, Clone, Copy)]
pub struct Motion {
    pub roll_deg: f64,
    pub pan_deg: f64,
    pub cut_at: Option<usize>,
    pub cut_deg: f64,
}

impl Motion {
    /// The follow test's motion without its cut: a roll of 0.3°/frame and a slow pan.
    pub const FOLLOW: Motion = Motion {
        roll_deg: 0.3,
        pan_deg: 0.002,
        cut_at: None,
        cut_deg: 0.0,
    };

    pub fn camera(&self, i: usize) -> Rotation3<f64> {
        let cut = match self.cut_at {
            Some(c) if (c..c + 3).contains(&i) => self.cut_deg,
            _ => 0.0,
        };
        let roll = Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::z()),
            (self.roll_deg * i as f64 + cut).to_radians(),
        );
        let pan = Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::y()),
            (self.pan_deg * i as f64).to_radians(),
        );
        pan * roll
    }
}

pub struct Frame {
    pub image: RgbImage,
    pub truth: Pose,
    pub mask_bbox: Option<BBox>,
    pub mask: Mask,
}

/// Frame `i` of the sequence: the re-view, its brightness scaled by 1 ± 8 % (slow drift) and a
/// deterministic ±4 grey-level noise.
pub fn frame(case: &Case, motion: &Motion, i: usize) -> Frame {
    let camera = motion.camera(i);
    let v = re_view(&case.frame, &case.mask, &case.k, &case.gt, &camera);
    let gain = 1.0 + 0.08 * (i as f64 * 0.2).sin();
    let mut image = v.frame;
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ (i as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    for p in image.pixels_mut() {
        for c in p.0.iter_mut() {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = (state % 9) as f64 - 4.0;
            *c = (*c as f64 * gain + noise).round().clamp(0.0, 255.0) as u8;
        }
    }
    let mask = Mask::from_luma(&v.mask);
    let (w, h) = image.dimensions();
    Frame {
        mask_bbox: mask.bbox_in_frame(w, h).map(|(b, _)| b),
        mask,
        image,
        truth: v.pose,
    }
}

/// The angle (degrees) between the estimated motion R_i R_0ᵀ and the true one.
pub fn motion_error_deg(est0: &Pose, est: &Pose, true0: &Pose, truth: &Pose) -> f64 {
    let a = est.rotation * est0.rotation.inverse();
    let b = truth.rotation * true0.rotation.inverse();
    incusreg_pnp::metrics::rotation_error_deg(&a, &b)
}

/// The distance (px) between the estimated and the true image motion of the point `c` (CT).
pub fn path_error_px(
    k: &Intrinsics,
    c: &nalgebra::Point3<f64>,
    est0: &Pose,
    est: &Pose,
    true0: &Pose,
    truth: &Pose,
) -> f64 {
    let p = |pose: &Pose| k.project(&pose.transform(c).coords).unwrap();
    ((p(est) - p(est0)) - (p(truth) - p(true0))).norm()
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// The tracker's default before the region term ran beside the network (2026-12-21): all seven
/// of its iterations joined with the network's pose after it, the contour found anew at each
/// scale and after the frame to learn from, RANSAC's 1000 hypotheses.
pub fn serial_before(options: &TrackerOptions) -> TrackerOptions {
    let mut o = options.clone();
    if let Some(r) = o.region.as_mut() {
        r.unanchored_iterations = 0;
        r.joint.term.contour_per_scale = true;
        r.learn_from_refinement = false;
    }
    o.follow.pnp.max_iterations = incusreg_pnp::PnpOptions::default().max_iterations;
    o
}
